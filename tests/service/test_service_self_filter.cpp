// The self-filter in the service (issue 15; docs/self_filter.md, docs/protocol.md version 2): a
// scene with the Panda in view, rendered by `forcefield render --robot panda`, streamed to
// `serve --robot panda` with each frame's joint state. The service's volume equals `fuse --robot
// panda` of the same frames voxel for voxel (and differs from the unfiltered fuse, so the mask did
// something); a frame without its joint state is refused and counted, and changes nothing; the
// replay path reads the dataset's joints.txt and gives the same volume.
#include <cstring>

#include "service_harness.h"

#include "dataset/joints.h"
#include "dataset/volume_io.h"

namespace forcefield::service_test {
namespace {

// The scene of tests/cli/test_cli_robot.sh (tests/support/robot_scene.json): the ready-pose arm
// on a table, a box beside it, four external views on an arc; and its volume.
fs::path robot_scene_file() { return fs::path(FORCEFIELD_SOURCE_DIR) / "tests" / "support" / "robot_scene.json"; }

std::vector<std::string> robot_volume_args() {
  return {"--resolution",   "48",   "--size-m", "1.44",    "--min-corner-m", "-0.52,-0.72,-0.06",
          "--truncation-m", "0.08", "--merge",  "average", "--forget-rate",  "0"};
}

class ServiceSelfFilter : public ::testing::Test {
 protected:
  void SetUp() override {
    dataset_dir_ = work_.path() / "robot";
    ASSERT_EQ(run_forcefield({"render", "--scene", robot_scene_file().string(), "--out", dataset_dir_.string(),
                              "--robot", "panda"},
                             runtime_.path(), work_.path() / "render.log"),
              0)
        << read_file(work_.path() / "render.log");
    dataset_ = load_tum_dataset(dataset_dir_);
    const std::optional<JointStates> states = load_optional_joint_states(dataset_dir_);
    ASSERT_TRUE(states) << "render --robot wrote no joints.txt";
    std::vector<double> stamps;
    for (const DatasetFrame& f : dataset_.frames) stamps.push_back(f.timestamp_s);
    for (const std::optional<size_t>& j : associate_joint_states(stamps, *states)) {
      ASSERT_TRUE(j);
      const JointAngles& q = states->q_rad[*j];
      q_rad_.emplace_back(q.data(), q.data() + q.size());
    }
  }

  /// `fuse` of the dataset with the test volume, plus `more`; the volume it wrote.
  VolumeFile fuse(const std::string& tag, std::vector<std::string> more) {
    const fs::path out = work_.path() / tag;
    std::vector<std::string> args{"fuse", "--dataset", dataset_dir_.string(), "--out", out.string()};
    for (const std::string& a : robot_volume_args()) args.push_back(a);
    args.insert(args.end(), more.begin(), more.end());
    const fs::path log = work_.path() / (tag + ".log");
    EXPECT_EQ(run_forcefield(args, runtime_.path(), log), 0) << read_file(log);
    return read_volume_dir(out);
  }

  std::vector<std::string> serve_args(std::vector<std::string> more) const {
    std::vector<std::string> a = robot_volume_args();
    for (const char* s : {"--robot", "panda", "--robot-margin-m", "0.03"}) a.emplace_back(s);
    a.insert(a.end(), more.begin(), more.end());
    return a;
  }
  std::string name(const std::string& tag) const { return tag + "-" + std::to_string(::getpid()); }

  TempDir runtime_{"rt"};
  TempDir work_{"selffilter"};
  fs::path dataset_dir_;
  TumDataset dataset_;
  std::vector<std::vector<double>> q_rad_;  // per dataset frame
};

bool same_voxels(const VolumeFile& a, const VolumeFile& b) {
  return a.data.tsdf_m.size() == b.data.tsdf_m.size() &&
         std::memcmp(a.data.tsdf_m.data(), b.data.tsdf_m.data(), a.data.tsdf_m.size() * sizeof(float)) == 0 &&
         std::memcmp(a.data.weight.data(), b.data.weight.data(), a.data.weight.size() * sizeof(float)) == 0;
}

TEST_F(ServiceSelfFilter, FramesWithTheirJointStateAreMaskedAsFuseMasksThemAndFramesWithoutAreRefused) {
  ServiceProcess service(runtime_.path(), name("self"), serve_args({}), work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  nlohmann::json status = c.status();
  ASSERT_TRUE(status["self_filter"].is_object()) << status.dump();
  EXPECT_EQ(status["self_filter"]["margin_m"], 0.03);
  EXPECT_EQ(status["self_filter"]["blocks_forgetting"], false);

  // Without its joint state the frame is refused, counted, and nothing is integrated.
  const WireFrame bare = wire_frame(dataset_, 0, true);
  const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
  while (!c.send_frame(bare.header, bare.pixels)) {
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the ingest plane never took the frame";
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  while (std::chrono::steady_clock::now() < deadline) {
    status = c.status();
    if (status["frames"]["rejected"].contains("joint_state_mismatch")) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(status["frames"]["rejected"]["joint_state_mismatch"], 1) << status.dump();
  EXPECT_EQ(status["frames"]["integrated"], 0);
  EXPECT_EQ(status["self_filter"]["frames_masked"], 0);

  // With it (version 2), every frame; alternately 16UC1 and 32FC1 as the other end-to-end tests.
  for (size_t f = 0; f < dataset_.frames.size(); ++f) {
    const WireFrame w = wire_frame(dataset_, f, f % 2 == 0);
    while (!c.send_frame(w.header, w.pixels, q_rad_[f])) {
      ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the ingest plane never took frame " << f;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    wait_integrated(c, f + 1);
  }
  status = c.status();
  EXPECT_EQ(status["self_filter"]["frames_masked"], dataset_.frames.size());
  const auto masked_pixels = status["self_filter"]["masked_pixels"].get<uint64_t>();
  EXPECT_GT(masked_pixels, 0u);
  const fs::path saved = work_.path() / "saved";
  c.save(saved);
  c.stop();
  EXPECT_EQ(service.wait_for_exit().value_or(-1), 0) << read_file(service.log());

  const VolumeFile served = read_volume_dir(saved);
  const VolumeFile filtered = fuse("filtered", {"--robot", "panda", "--robot-margin-m", "0.03"});
  const VolumeFile plain = fuse("plain", {});
  EXPECT_EQ(served.frames, filtered.frames);
  EXPECT_TRUE(same_voxels(served, filtered)) << "the service's volume is not `fuse --robot` of the same frames";
  EXPECT_FALSE(same_voxels(served, plain)) << "the mask changed nothing: the test would not see a missing filter";
  // The same pixels as fuse counts.
  EXPECT_NE(read_file(work_.path() / "filtered.log")
                .find("fuse: " + std::to_string(masked_pixels) + " pixels on or near the robot masked"),
            std::string::npos)
      << "service masked " << masked_pixels << "; " << read_file(work_.path() / "filtered.log");
}

TEST_F(ServiceSelfFilter, ReplayReadsTheDatasetJointsAndGivesTheSameVolume) {
  const fs::path saved = work_.path() / "replayed";
  ServiceProcess service(runtime_.path(), name("replay"),
                         serve_args({"--replay", dataset_dir_.string(), "--rate", "10000", "--no-drop",
                                     "--save-on-exit", saved.string(), "--robot-hidden-decay", "0.25"}),
                         work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  const nlohmann::json status = wait_integrated(c, dataset_.frames.size());
  EXPECT_EQ(status["frames"]["dropped"], 0) << "--no-drop dropped a frame";
  EXPECT_EQ(status["self_filter"]["frames_masked"], dataset_.frames.size());
  EXPECT_EQ(status["self_filter"]["hidden_decay_rate"], 0.25);
  c.stop();
  ASSERT_EQ(service.wait_for_exit().value_or(-1), 0) << read_file(service.log());
  // The hidden decay too (docs/merging.md, "What the robot hides"), as fuse applies it.
  const VolumeFile filtered =
      fuse("filtered", {"--robot", "panda", "--robot-margin-m", "0.03", "--robot-hidden-decay", "0.25"});
  const VolumeFile served = read_volume_dir(saved);
  EXPECT_TRUE(same_voxels(served, filtered));
  const VolumeFile without = fuse("without", {"--robot", "panda", "--robot-margin-m", "0.03"});
  EXPECT_FALSE(same_voxels(served, without)) << "the hidden decay changed nothing: the test would not see it dropped";
}

}  // namespace
}  // namespace forcefield::service_test
