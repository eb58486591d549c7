// forcefield query: forces at control points from a volume written by `forcefield fuse`.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "dataset/points_csv.h"
#include "dataset/volume_io.h"
#include "forcefield/camera.h"
#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/force_query.h"
#include "forcefield/tsdf_volume.h"

namespace forcefield::cli {
namespace {

Eigen::Matrix4d parse_pose(const std::string& text) {
  std::stringstream ss(text);
  std::string field;
  std::vector<double> v;
  while (std::getline(ss, field, ',')) v.push_back(std::stod(field));
  if (v.size() != 7) {
    throw Error(ErrorCode::kInvalidArgument, "--ref-pose needs tx,ty,tz,qx,qy,qz,qw (7 numbers), got '" + text + "'");
  }
  return pose_from_tum({v[0], v[1], v[2]}, v[3], v[4], v[5], v[6]);
}

}  // namespace

int cmd_query(const std::vector<std::string>& argv) {
  ArgParser args("query",
                 "Force vectors (eq. 6) at control points from a volume written by `forcefield fuse`, and their\n"
                 "wrench (eq. 16–18). Writes CSV: x,y,z,fx,fy,fz,d,gx,gy,gz,observed_fraction,filled,status.");
  args.option("volume", "DIR", "volume directory (tsdf.npy, weight.npy, volume.json) (required)");
  args.option("points", "FILE.csv", "control points x,y,z in the world frame, metres (required)");
  args.option("out", "FILE", "write the CSV here instead of standard output");
  args.option("wrench-out", "FILE", "write the wrench as CSV here instead of a '# wrench' last line");
  args.option("ref-pose", "TX,TY,TZ,QX,QY,QZ,QW", "pose T_W_R of the wrench's reference frame (default identity)");
  args.option("wrench-max", "F", "clamp of the wrench magnitude f_max (default 100, force units 1/m)");
  args.option("n", "N", "neighbourhood size n, odd, 3..15 (default 3)");
  args.option("step", "S", "step s: sample every s-th voxel (default 2, the paper's)");
  args.option("sigma", "SAMPLES", "Gaussian sigma in samples (default n/6)");
  args.option("min-observed", "V", "fraction v of observed cells needed, (0, 1] (default 0.5)");
  args.option("f-max", "F", "saturation F_max of the clamp Psi, 1/m (default 100)");
  args.option("clamp", "hard|tanh", "shape of Psi (default tanh)");
  args.option("distance", "trilinear|nearest", "how d is read at the point (default trilinear)");
  args.option("fill", "plane|nearest|arrival", "completion of unobserved cells (default plane; nearest = paper)");
  args.flag("truncated-unobserved", "treat cells at +-mu as unobserved (and fill them)");
  args.flag("cpu", "use the double-precision CPU reference on a host copy of the volume (no Vulkan)");
  args.option("backend", "auto|device|host",
              "force pass on the device or on the host over the volume's memory "
              "(default auto: host on CPU devices such as lavapipe)");
  add_engine_options(args);
  if (!args.parse(argv)) return 0;

  ForceParams params;
  params.n = static_cast<int32_t>(args.get_int("n").value_or(params.n));
  params.step = static_cast<int32_t>(args.get_int("step").value_or(params.step));
  params.sigma_samples = args.get_double("sigma").value_or(default_sigma_samples(params.n));
  params.min_observed_fraction = args.get_double("min-observed").value_or(params.min_observed_fraction);
  params.f_max = args.get_double("f-max").value_or(params.f_max);
  if (const auto v = args.get("clamp")) params.clamp = parse_force_clamp(*v);
  if (const auto v = args.get("distance")) params.distance = parse_distance_sampling(*v);
  if (const auto v = args.get("fill")) params.fill = parse_fill_rule(*v);
  params.truncated_as_unobserved = args.has("truncated-unobserved");
  validate(params);
  const Eigen::Matrix4d T_W_R =
      args.has("ref-pose") ? parse_pose(args.require("ref-pose")) : Eigen::Matrix4d::Identity();
  validate_pose(T_W_R);
  const double wrench_max = args.get_double("wrench-max").value_or(100.0);

  const VolumeFile file = read_volume_dir(args.require("volume"));
  const std::vector<Eigen::Vector3d> points = read_points_csv(args.require("points"));

  std::vector<ForceResult> results;
  std::string device = "CPU reference (double)";
  double gpu_ms = -1;
  std::unique_ptr<Engine> engine;
  if (args.has("cpu")) {
    results = compute_forces_cpu(file.config, file.data, points, params);
  } else {
    engine = std::make_unique<Engine>(engine_options_from(args));
    TsdfVolume volume(*engine, file.config);
    volume.write(file.data);
    ForceQueryOptions query_options;
    const std::string backend = args.get("backend", "auto");
    if (backend == "device")
      query_options.backend = ForceBackend::kDevice;
    else if (backend == "host")
      query_options.backend = ForceBackend::kHost;
    else if (backend != "auto")
      throw Error(ErrorCode::kInvalidArgument, "--backend must be auto, device or host");
    ForceQuery query(*engine, volume, query_options);
    results = query.compute(points, params);
    gpu_ms = query.last_gpu_ms();
    device = engine->device().name + std::string(" (") + to_string(query.backend()) + " path)";
    fail_on_validation_messages(*engine);
  }
  const Wrench wrench = combine_wrench(results, points, T_W_R, wrench_max);

  std::ofstream file_out;
  if (args.has("out")) {
    file_out.open(args.require("out"));
    if (!file_out) throw Error(ErrorCode::kIo, "cannot write " + args.require("out"));
  }
  std::ostream& out = args.has("out") ? static_cast<std::ostream&>(file_out) : std::cout;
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
  if (args.has("wrench-out")) {
    std::ofstream wf(args.require("wrench-out"));
    if (!wf) throw Error(ErrorCode::kIo, "cannot write " + args.require("wrench-out"));
    wf << "fx,fy,fz,tx,ty,tz,n_cp,scale\n" << w.str() << '\n';
  } else {
    out << "# wrench_R fx,fy,fz,tx,ty,tz,n_cp,scale: " << w.str() << '\n';
  }
  std::fprintf(stderr, "query: %zu control points on %s%s\n", points.size(), device.c_str(),
               gpu_ms >= 0 ? (", " + std::to_string(gpu_ms) + " ms GPU").c_str() : "");
  return 0;
}

}  // namespace forcefield::cli
