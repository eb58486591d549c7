// `forcefield serve`'s options and operations besides the end-to-end path: a JSON config file that
// command-line flags override, --replay of a dataset (with --loop), reset, run-time force
// parameters, and `forcefield client` against a live service.
#include "service_harness.h"

#include "forcefield/force.h"

namespace forcefield::service_test {
namespace {

std::string name_of(const std::string& tag) { return tag + "-" + std::to_string(::getpid()); }

class ServiceOptions : public ::testing::Test {
 protected:
  TempDir runtime_{"rt"};
  TempDir work_{"opts"};
};

TEST_F(ServiceOptions, AJsonConfigFileSetsOptionsAndFlagsOverrideIt) {
  const fs::path config = work_.path() / "serve.json";
  std::ofstream(config) << R"({"resolution": 48, "size-m": 0.24, "min-corner-m": [-0.12, -0.12, 0.0],
                               "merge": "average", "n": 5, "step": 1, "truncated-unobserved": true})";
  ServiceProcess service(runtime_.path(), name_of("cfg"), {"--config", config.string(), "--n", "9"},
                         work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  const nlohmann::json s = c.status();
  EXPECT_EQ(s["volume"]["dims"], nlohmann::json::array({48, 48, 48}));
  EXPECT_EQ(s["volume"]["merge"], "average");
  EXPECT_DOUBLE_EQ(s["volume"]["min_corner_m"][0].get<double>(), -0.12);
  EXPECT_EQ(s["force_params"]["n"], 9) << "the flag overrides the file";
  EXPECT_EQ(s["force_params"]["step"], 1);
  EXPECT_EQ(s["force_params"]["truncated_unobserved"], true);
  c.stop();
  EXPECT_EQ(service.wait_for_exit().value_or(-1), 0);

  // An unknown key or a bad value is an error naming it; nothing starts.
  const fs::path bad = work_.path() / "bad.json";
  std::ofstream(bad) << R"({"resolution": 48, "colour": "blue"})";
  const fs::path log = work_.path() / "bad.log";
  EXPECT_EQ(run_forcefield({"serve", "--name", name_of("bad"), "--config", bad.string()}, runtime_.path(), log), 1);
  EXPECT_NE(read_file(log).find("colour"), std::string::npos) << read_file(log);
  std::ofstream(bad) << R"({"n": 4})";
  EXPECT_EQ(run_forcefield({"serve", "--name", name_of("bad"), "--config", bad.string()}, runtime_.path(), log), 1);
  EXPECT_NE(read_file(log).find("--n"), std::string::npos) << read_file(log);
}

TEST_F(ServiceOptions, ReplayFeedsADatasetAndLoopsIt) {
  const fs::path dataset = work_.path() / "dataset";
  render_dataset(dataset, runtime_.path(), 5);
  std::vector<std::string> args = test_volume_args();
  for (const std::string& a : std::vector<std::string>{"--replay", dataset.string(), "--rate", "50", "--loop"}) {
    args.push_back(a);
  }
  ServiceProcess service(runtime_.path(), name_of("replay"), args, work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  // Looping: more frames arrive than the dataset holds.
  const nlohmann::json s = wait_integrated(c, 12);
  EXPECT_GE(s["frames"]["received"].get<uint64_t>(), 12u);
  EXPECT_TRUE(s["map"]["newest_stamp_ns"].is_number());
}

TEST_F(ServiceOptions, ResetEmptiesTheMapAndForceParametersChangeAtRunTime) {
  const fs::path dataset = work_.path() / "dataset";
  render_dataset(dataset, runtime_.path(), 6);
  const TumDataset d = load_tum_dataset(dataset);
  std::vector<std::string> args = test_volume_args();
  for (const char* a : {"--stale-after-ms", "60000"}) args.emplace_back(a);
  ServiceProcess service(runtime_.path(), name_of("reset"), args, work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  stream_all(c, d);
  const client::RealtimeSet set = c.register_set("p", std::vector<Eigen::Vector3d>{{0.03, 0.0, 0.095}});
  const Eigen::Isometry3d at = Eigen::Isometry3d::Identity();
  const client::Result before = pose_result(set, at);
  ASSERT_TRUE(before.ok());
  EXPECT_GT(before.points[0].force_W.norm(), 0.0);
  c.set_force_params({{"n", 7}, {"step", 1}});
  EXPECT_EQ(c.status()["force_params"]["n"], 7);
  const client::Result n7 = pose_result(set, at);
  EXPECT_NE(n7.points[0].force_W, before.points[0].force_W) << "n = 7 gave the n = 3 force";
  c.reset();
  const nlohmann::json s = c.status();
  EXPECT_EQ(s["map"]["frames"], 0);
  const client::Result after = pose_result(set, at);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after.map_frames, 0u);
  EXPECT_EQ(after.points[0].force_W.norm(), 0.0) << "an empty map has no forces";
  EXPECT_NE(after.points[0].status & force_status::kInsufficientlyObserved, 0u);
}

TEST_F(ServiceOptions, TheClientCommandTalksToALiveService) {
  const std::string name = name_of("cli");
  ServiceProcess service(runtime_.path(), name, test_volume_args(), work_.path() / "serve.log");
  service.wait_ready();
  const fs::path log = work_.path() / "client.log";
  ASSERT_EQ(run_forcefield({"client", "status", "--name", name}, runtime_.path(), log), 0) << read_file(log);
  const std::string status = read_file(log);
  EXPECT_NE(status.find("\"frames\""), std::string::npos) << status;
  const fs::path saved = work_.path() / "saved";
  ASSERT_EQ(run_forcefield({"client", "save", saved.string(), "--name", name}, runtime_.path(), log), 0)
      << read_file(log);
  EXPECT_TRUE(fs::exists(saved / "volume.json"));
  EXPECT_TRUE(fs::exists(saved / "service.json"));
  EXPECT_EQ(run_forcefield({"client", "reset", "--name", name}, runtime_.path(), log), 0) << read_file(log);
  EXPECT_EQ(run_forcefield({"client", "stop", "--name", name}, runtime_.path(), log), 0) << read_file(log);
  EXPECT_EQ(service.wait_for_exit().value_or(-1), 0) << read_file(service.log());
}

}  // namespace
}  // namespace forcefield::service_test
