// End to end: `forcefield serve` as a separate process on ipc:// endpoints, a rendered scene
// streamed through the C++ client, control points registered, forces read from shared memory —
// and compared with what `forcefield query` computes on the volume the service saved; the saved
// volume compared with `forcefield fuse` of the same frames.
#include <cmath>
#include <cstring>

#include "service_harness.h"

#include "dataset/volume_io.h"
#include "forcefield/force.h"

namespace forcefield::service_test {
namespace {

/// `forcefield query` prints 9 significant digits: a force of F (1/m) read back from its CSV is
/// within F·1e-8 of the value computed; this bound covers that with margin (1/m, or m for d).
constexpr double kQueryCsvRelTolerance = 1e-7;
/// ... and an absolute floor for values near zero (1/m, or m).
constexpr double kQueryCsvAbsTolerance = 1e-9;

bool close(double a, double b) {
  return std::abs(a - b) <= kQueryCsvAbsTolerance + kQueryCsvRelTolerance * std::max(std::abs(a), std::abs(b));
}

std::vector<std::vector<std::string>> read_csv(const fs::path& file) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

// Control points around the box and the sphere, in a link frame L placed at T_W_L.
std::vector<Eigen::Vector3d> link_points_L() {
  return {{0.0, 0.0, 0.0}, {0.02, 0.0, 0.0}, {0.0, 0.02, 0.01}, {-0.02, -0.01, 0.02}};
}

Eigen::Isometry3d link_pose(double x_m) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 0.1, 1.0).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.03 + x_m, 0.01, 0.095);  // 1.5–3 cm above the box
  return T;
}

class ServiceEndToEnd : public ::testing::Test {
 protected:
  void SetUp() override {
    dataset_dir_ = work_.path() / "dataset";
    render_dataset(dataset_dir_, runtime_.path());
    dataset_ = load_tum_dataset(dataset_dir_);
  }
  std::vector<std::string> serve_args(std::vector<std::string> more = {}) const {
    std::vector<std::string> a = test_volume_args();
    for (const char* s : {"--n", "7", "--step", "1", "--stale-after-ms", "60000"}) a.emplace_back(s);
    a.insert(a.end(), more.begin(), more.end());
    return a;
  }
  std::string name(const std::string& tag) const { return tag + "-" + std::to_string(::getpid()); }

  TempDir runtime_{"rt"};
  TempDir work_{"e2e"};
  fs::path dataset_dir_;
  TumDataset dataset_;
};

TEST_F(ServiceEndToEnd, SharedMemoryForcesEqualQueryOnTheSavedVolumeAndTheVolumeEqualsFuse) {
  ServiceProcess service(runtime_.path(), name("e2e"), serve_args(), work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  stream_all(c, dataset_);
  const nlohmann::json status = c.status();
  EXPECT_EQ(status["frames"]["integrated"], dataset_.frames.size());
  EXPECT_EQ(status["frames"]["dropped"], 0);

  const std::vector<Eigen::Vector3d> p_L = link_points_L();
  Eigen::Matrix4d T_L_R = Eigen::Matrix4d::Identity();
  T_L_R.topRightCorner<3, 1>() = Eigen::Vector3d(0.0, 0.0, -0.05);
  const client::RealtimeSet set = c.register_set("link7", p_L, T_L_R);
  const Eigen::Isometry3d T_W_L = link_pose(0.0);
  const client::Result r = pose_result(set, T_W_L);
  ASSERT_TRUE(r.ok()) << client::to_string(r.status);
  EXPECT_EQ(r.flags, 0u);
  EXPECT_EQ(r.map_frames, dataset_.frames.size());
  EXPECT_EQ(r.map_stamp_ns, static_cast<int64_t>(std::llround(dataset_.frames.back().timestamp_s * 1e9)));
  ASSERT_EQ(r.point_count, p_L.size());

  const fs::path saved = work_.path() / "saved";
  c.save(saved);

  // The saved volume is `fuse` of the same frames, voxel for voxel (16UC1 and 32FC1 frames alike).
  const fs::path fused = work_.path() / "fused";
  std::vector<std::string> fuse_args{"fuse", "--dataset", dataset_dir_.string(), "--out", fused.string()};
  for (const std::string& a : test_volume_args()) fuse_args.push_back(a);
  ASSERT_EQ(run_forcefield(fuse_args, runtime_.path(), work_.path() / "fuse.log"), 0)
      << read_file(work_.path() / "fuse.log");
  const VolumeFile a = read_volume_dir(saved), b = read_volume_dir(fused);  // NOLINT
  EXPECT_EQ(a.frames, b.frames);
  ASSERT_EQ(a.data.tsdf_m.size(), b.data.tsdf_m.size());
  EXPECT_EQ(std::memcmp(a.data.tsdf_m.data(), b.data.tsdf_m.data(), a.data.tsdf_m.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(a.data.weight.data(), b.data.weight.data(), a.data.weight.size() * sizeof(float)), 0);

  // `forcefield query` at the same world points, with the same force options and reference pose.
  const fs::path points_csv = work_.path() / "points.csv";
  {
    std::ofstream out(points_csv);
    out.precision(17);
    for (const Eigen::Vector3d& p : p_L) {
      const Eigen::Vector3d p_W = T_W_L * p;
      out << p_W.x() << ',' << p_W.y() << ',' << p_W.z() << '\n';
    }
  }
  const Eigen::Isometry3d T_W_R = T_W_L * Eigen::Isometry3d(T_L_R);
  const Eigen::Quaterniond q_W_R(T_W_R.linear());
  std::ostringstream ref;
  ref.precision(17);
  ref << T_W_R.translation().x() << ',' << T_W_R.translation().y() << ',' << T_W_R.translation().z() << ',' << q_W_R.x()
      << ',' << q_W_R.y() << ',' << q_W_R.z() << ',' << q_W_R.w();
  const fs::path forces_csv = work_.path() / "forces.csv", wrench_csv = work_.path() / "wrench.csv";
  ASSERT_EQ(
      run_forcefield({"query", "--volume", saved.string(), "--points", points_csv.string(), "--n", "7", "--step", "1",
                      "--ref-pose", ref.str(), "--out", forces_csv.string(), "--wrench-out", wrench_csv.string()},
                     runtime_.path(), work_.path() / "query.log"),
      0)
      << read_file(work_.path() / "query.log");
  const auto rows = read_csv(forces_csv);
  ASSERT_EQ(rows.size(), p_L.size() + 1);  // header + one row per point
  int with_force = 0;
  for (size_t i = 0; i < p_L.size(); ++i) {
    const auto& row = rows[i + 1];  // x,y,z,fx,fy,fz,d,gx,gy,gz,observed_fraction,filled,status
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(close(r.points[i].force_W[k], std::stod(row[3 + k])))
          << "point " << i << " axis " << k << ": shm " << r.points[i].force_W[k] << " query " << row[3 + k];
    }
    EXPECT_TRUE(close(r.points[i].distance_m, std::stod(row[6]))) << "point " << i;
    EXPECT_EQ(force_status::names(r.points[i].status), row[12]) << "point " << i;
    with_force += r.points[i].force_W.norm() > 0;
  }
  EXPECT_GE(with_force, 2) << "the control points should feel the box or the sphere";
  const auto wrench = read_csv(wrench_csv);  // fx,fy,fz,tx,ty,tz,n_cp,scale
  ASSERT_EQ(wrench.size(), 2u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(close(r.force_R[k], std::stod(wrench[1][k]))) << "force_R " << k;
    EXPECT_TRUE(close(r.torque_R[k], std::stod(wrench[1][3 + k]))) << "torque_R " << k;
  }
  EXPECT_EQ(r.n_cp, std::stoul(wrench[1][6]));

  c.stop();
  EXPECT_EQ(service.wait_for_exit().value_or(-1), 0) << read_file(service.log());
}

TEST_F(ServiceEndToEnd, SigtermSavesAndARestartWithLoadServesTheSameForces) {
  const fs::path on_exit = work_.path() / "on-exit";
  client::Result before;
  {
    ServiceProcess service(runtime_.path(), name("restart"), serve_args({"--save-on-exit", on_exit.string()}),
                           work_.path() / "serve1.log");
    service.wait_ready();
    client::ServiceClient c = service.client();
    stream_all(c, dataset_);
    c.set_force_params({{"n", 9}});  // changed at run time: the saved service.json must carry it
    const client::RealtimeSet set = c.register_set("tool", link_points_L());
    before = pose_result(set, link_pose(0.01));
    ASSERT_TRUE(before.ok());
    EXPECT_EQ(service.stop_with(SIGTERM).value_or(-1), 0) << read_file(service.log());
  }
  ASSERT_TRUE(fs::exists(on_exit / "volume.json")) << "SIGTERM with --save-on-exit wrote nothing";
  // Restarted from the saved volume, with none of the force options: they come from service.json.
  std::vector<std::string> args = {"--load", on_exit.string(), "--stale-after-ms", "60000"};
  ServiceProcess service(runtime_.path(), name("restart"), args, work_.path() / "serve2.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  const nlohmann::json status = c.status();
  EXPECT_EQ(status["force_params"]["n"], 9);
  EXPECT_EQ(status["map"]["frames"], dataset_.frames.size());
  const client::RealtimeSet set = c.register_set("tool", link_points_L());
  const client::Result after = pose_result(set, link_pose(0.01));
  ASSERT_TRUE(after.ok());
  ASSERT_EQ(after.point_count, before.point_count);
  for (uint32_t i = 0; i < after.point_count; ++i) {
    EXPECT_EQ(after.points[i].force_W, before.points[i].force_W) << "point " << i;  // bit for bit
    EXPECT_EQ(after.points[i].distance_m, before.points[i].distance_m) << "point " << i;
    EXPECT_EQ(after.points[i].status, before.points[i].status) << "point " << i;
  }
  EXPECT_EQ(after.force_R, before.force_R);
  EXPECT_EQ(after.torque_R, before.torque_R);
}

}  // namespace
}  // namespace forcefield::service_test
