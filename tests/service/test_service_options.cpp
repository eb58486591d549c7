// `forcefield serve`'s options and operations besides the end-to-end path: a JSON config file that
// command-line flags override, --replay of a dataset (with --loop), reset, run-time force
// parameters, `forcefield client` against a live service, and --rt-cpu's thread placement.
#include <sched.h>

#include <fstream>
#include <sstream>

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
                               "merge": "average", "n": 5, "step": 1, "truncated-unobserved": true,
                               "forget-rate": 0.25, "forget-came": "always"})";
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
  EXPECT_EQ(s["integration"]["forget_rate"], 0.25) << "forgetting (docs/merging.md) from the file";
  EXPECT_EQ(s["integration"]["forget_came"], "always") << "not the default, from the file";
  EXPECT_EQ(s["integration"]["forget_threshold_mu"], 0.5);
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
  EXPECT_EQ(s["map"]["newest_camera_id"], 0) << "a replayed dataset is camera 0";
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
  // serve's forgetting defaults (volume_options.h): on, with the seen-through "came" rule.
  EXPECT_EQ(c.status()["integration"]["forget_rate"], 0.5);
  EXPECT_EQ(c.status()["integration"]["forget_came"], "seen-through");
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

// Each thread's Cpus_allowed_list from /proc/<pid>/task/<tid>/status.
std::vector<std::string> thread_cpu_lists(pid_t pid) {
  std::vector<std::string> lists;
  for (const auto& task : fs::directory_iterator("/proc/" + std::to_string(pid) + "/task")) {
    std::ifstream in(task.path() / "status");
    std::string line;
    while (std::getline(in, line)) {
      if (line.rfind("Cpus_allowed_list:", 0) == 0) {
        std::istringstream fields(line.substr(18));
        std::string list;
        fields >> list;
        lists.push_back(list);
      }
    }
  }
  return lists;
}

TEST_F(ServiceOptions, RtCpuPutsTheForceThreadAloneOnItsCpuAndEveryOtherThreadElsewhere) {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  ASSERT_EQ(sched_getaffinity(0, sizeof(allowed), &allowed), 0);
  int first = -1;
  for (int c = 0; c < CPU_SETSIZE && first < 0; ++c) {
    if (CPU_ISSET(c, &allowed)) first = c;
  }
  ASSERT_GE(first, 0);
  // A CPU the process may not use is refused before anything starts, naming the CPUs it may use.
  {
    const fs::path log = work_.path() / "bad_cpu.log";
    std::vector<std::string> args{"serve", "--name", name_of("badcpu"), "--quiet", "--rt-cpu", "1023"};
    for (const std::string& a : test_volume_args()) args.push_back(a);
    EXPECT_EQ(run_forcefield(args, runtime_.path(), log), 1);
    EXPECT_NE(read_file(log).find("--rt-cpu 1023: this process may not run on that CPU"), std::string::npos)
        << read_file(log);
  }
  if (CPU_COUNT(&allowed) < 2) {
    // One CPU: nothing is left for the other threads, and the service says so.
    const fs::path log = work_.path() / "one_cpu.log";
    std::vector<std::string> args{"serve", "--name", name_of("onecpu"), "--quiet", "--rt-cpu", std::to_string(first)};
    for (const std::string& a : test_volume_args()) args.push_back(a);
    EXPECT_EQ(run_forcefield(args, runtime_.path(), log), 1);
    EXPECT_NE(read_file(log).find("it is the only CPU"), std::string::npos) << read_file(log);
    return;
  }
  std::vector<std::string> args = test_volume_args();
  args.push_back("--rt-cpu");
  args.push_back(std::to_string(first));
  ServiceProcess service(runtime_.path(), name_of("rtcpu"), args, work_.path() / "serve.log");
  service.wait_ready();
  // The force thread moves itself when it starts, and the service then moves every other thread
  // off the CPU (Mesa widens its disk-cache thread's mask to every CPU): wait for that line.
  const std::string moved = "serve: CPU " + std::to_string(first) + " reserved for the force thread";
  const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
  while (read_file(service.log()).find(moved) == std::string::npos && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_NE(read_file(service.log()).find(moved), std::string::npos) << read_file(service.log());
  const std::vector<std::string> lists = thread_cpu_lists(service.pid());
  const std::string alone = std::to_string(first);
  size_t on_reserved = 0, elsewhere = 0;
  for (const std::string& list : lists) {
    if (list == alone) {
      ++on_reserved;
      continue;
    }
    // Every other thread's list must leave `first` out: parse "a-b,c,..." ranges.
    bool includes = false;
    std::istringstream parts(list);
    std::string part;
    while (std::getline(parts, part, ',')) {
      const size_t dash = part.find('-');
      const int lo = std::stoi(part.substr(0, dash));
      const int hi = dash == std::string::npos ? lo : std::stoi(part.substr(dash + 1));
      includes = includes || (lo <= first && first <= hi);
    }
    EXPECT_FALSE(includes) << "a thread other than the force thread may run on CPU " << first << ": " << list;
    ++elsewhere;
  }
  EXPECT_EQ(on_reserved, 1u) << "exactly one thread (the force thread) on the reserved CPU";
  EXPECT_GE(elsewhere, 4u) << "main, integration, ingest and control, at least";
  // And it serves: a pose written is answered.
  client::ServiceClient c = service.client();
  const client::RealtimeSet set = c.register_set("probe", std::vector<Eigen::Vector3d>{{0.0, 0.0, 0.1}});
  const uint64_t seq =
      set.write_pose(Eigen::Vector3d(0, 0, 0.1), Eigen::Vector4d(0, 0, 0, 1), client::monotonic_now_ns());
  client::Result r;
  EXPECT_TRUE(set.wait_result(seq, 1'000'000, r));
  c.stop();
  EXPECT_EQ(service.wait_for_exit().value_or(-1), 0) << read_file(service.log());
}

}  // namespace
}  // namespace forcefield::service_test
