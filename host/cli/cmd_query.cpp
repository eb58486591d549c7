// forcefield query: forces at control points from a volume written by `forcefield fuse`.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/force_options.h"
#include "cli/option_types.h"
#include "dataset/points_csv.h"
#include "dataset/volume_io.h"
#include "forcefield/camera.h"
#include "forcefield/cpu_force_query.h"
#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/force_query.h"
#include "forcefield/tsdf_volume.h"

namespace forcefield::cli {
namespace {

// T_W_R from the seven values of --ref-pose (tx,ty,tz,qx,qy,qz,qw, TUM order); a pose that
// pose_from_tum or validate_pose refuses is an error naming the option.
Eigen::Matrix4d ref_pose_from(const std::vector<double>& v) {
  try {
    const Eigen::Matrix4d T_W_R = pose_from_tum({v[0], v[1], v[2]}, v[3], v[4], v[5], v[6]);
    validate_pose(T_W_R);
    return T_W_R;
  } catch (const Error& e) {
    throw Error(ErrorCode::kInvalidArgument, std::string("--ref-pose: ") + e.what());
  }
}

}  // namespace

int cmd_query(const std::vector<std::string>& argv) {
  auto app =
      make_command_app("query",
                       "Force vectors (eq. 6) at control points from a volume written by `forcefield fuse`, and their\n"
                       "wrench (eq. 16–18). Writes CSV: x,y,z,fx,fy,fz,d,gx,gy,gz,observed_fraction,filled,status.");
  std::filesystem::path volume_dir, points_file;
  std::optional<std::filesystem::path> out_file, wrench_file;
  add_path(*app, "--volume", volume_dir, "DIR", "volume directory (tsdf.npy, weight.npy, volume.json)")->required();
  add_path(*app, "--points", points_file, "FILE.csv",
           "control points x,y,z in the world frame, metres, one per line, at most " +
               std::to_string(kMaxControlPoints) + " (kMaxControlPoints)")
      ->required();
  add_path(*app, "--out", out_file, "FILE", "write the CSV here instead of standard output");
  add_path(*app, "--wrench-out", wrench_file, "FILE", "write the wrench as CSV here instead of a '# wrench' last line");
  std::optional<std::vector<double>> ref_pose;
  add_real_list(*app, "--ref-pose", ref_pose, 7, RealRange::finite(), "TX,TY,TZ,QX,QY,QZ,QW",
                "pose T_W_R of the wrench's reference frame, metres and a quaternion (default identity)");
  ForceOptionValues force_options;
  add_force_options(*app, force_options);
  bool cpu = false;
  add_flag(*app, "--cpu", cpu,
           "use the literal eq. 6-15 reference (CpuForceQuery, double precision; slow, for checks) on a host copy of "
           "the volume (no Vulkan)");
  std::string backend = "auto";
  CLI::Option* backend_option =
      add_choice(*app, "--backend", backend, {"auto", "device", "host"}, "force backend",
                 "force pass on the device or on the host over the volume's memory (auto: host on CPU devices such as "
                 "lavapipe)");
  EngineOptionValues engine_options;
  add_engine_options(*app, engine_options);
  if (!parse_command_line(*app, argv)) return 0;
  if (cpu) {
    for (const CLI::Option* o : {backend_option, engine_options.device_option, engine_options.validate_option}) {
      if (given(o)) warn_ignored(*app, o->get_name(), "does nothing with --cpu (no Vulkan device is used)");
    }
  }

  const ForceParams params = force_params_from(force_options);
  const double wrench_max = force_options.wrench_max;
  const Eigen::Matrix4d T_W_R = ref_pose ? ref_pose_from(*ref_pose) : Eigen::Matrix4d::Identity();

  const VolumeFile file = read_volume_dir(volume_dir);
  if (file.format_version < kVolumeFormatVersion) {
    std::fprintf(stderr,
                 "forcefield query: warning: %s/volume.json is an older format without array sizes and checksums, "
                 "so nothing proves its files belong together; re-fuse it to add them\n",
                 volume_dir.string().c_str());
  }
  const std::vector<Eigen::Vector3d> points = read_points_csv(points_file);

  std::vector<ForceResult> results;
  std::string device = "CPU reference (CpuForceQuery: eq. 6-15 literally, double)";
  double gpu_ms = -1;
  std::unique_ptr<Engine> engine;
  if (cpu) {
    results = CpuForceQuery(file.config, file.data).compute(points, params);
  } else {
    engine = std::make_unique<Engine>(engine_options_from(engine_options));
    TsdfVolume volume(*engine, file.config);
    volume.write(file.data);
    ForceQueryOptions query_options;
    if (backend == "device") query_options.backend = ForceBackend::kDevice;
    if (backend == "host") query_options.backend = ForceBackend::kHost;
    ForceQuery query(*engine, volume, query_options);
    results = query.compute(points, params);
    gpu_ms = query.last_gpu_ms();
    device = engine->device().name + std::string(" (") + to_string(query.backend()) + " path)";
    fail_on_validation_messages(*engine);
  }
  const Wrench wrench = combine_wrench(results, points, T_W_R, wrench_max, params.wrench_mean);

  std::ofstream file_out;
  if (out_file) {
    file_out.open(*out_file);
    if (!file_out) throw Error(ErrorCode::kIo, "--out: cannot write " + out_file->string());
  }
  std::ostream& out = out_file ? static_cast<std::ostream&>(file_out) : std::cout;
  out.precision(9);
  out << "x,y,z,fx,fy,fz,d,gx,gy,gz,observed_fraction,filled,status\n";
  for (size_t i = 0; i < points.size(); ++i) {
    const ForceResult& r = results[i];
    out << points[i].x() << ',' << points[i].y() << ',' << points[i].z() << ',' << r.force_W.x() << ',' << r.force_W.y()
        << ',' << r.force_W.z() << ',' << r.distance_m << ',' << r.gradient_W.x() << ',' << r.gradient_W.y() << ','
        << r.gradient_W.z() << ',' << r.observed_fraction << ',' << r.filled << ',' << force_status::names(r.status)
        << '\n';
  }
  std::ostringstream w;
  w.precision(9);
  w << wrench.force_R.x() << ',' << wrench.force_R.y() << ',' << wrench.force_R.z() << ',' << wrench.torque_R.x() << ','
    << wrench.torque_R.y() << ',' << wrench.torque_R.z() << ',' << wrench.n_cp << ',' << wrench.scale;
  if (wrench_file) {
    std::ofstream wf(*wrench_file);
    if (!wf) throw Error(ErrorCode::kIo, "--wrench-out: cannot write " + wrench_file->string());
    wf << "fx,fy,fz,tx,ty,tz,n_cp,scale\n" << w.str() << '\n';
  } else {
    out << "# wrench_R fx,fy,fz,tx,ty,tz,n_cp,scale: " << w.str() << '\n';
  }
  std::fprintf(stderr, "query: %zu control points on %s%s\n", points.size(), device.c_str(),
               gpu_ms >= 0 ? (", " + std::to_string(gpu_ms) + " ms GPU").c_str() : "");
  return 0;
}

}  // namespace forcefield::cli
