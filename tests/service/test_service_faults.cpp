// Faults, each a test: bad messages, a frame flood, clients killed mid-message and while holding the
// segment, clients that never read, a second service on the same name or endpoint, stale results.
#include <sys/mman.h>

#include <atomic>
#include <cstdlib>
#include <cstring>

#include <zmq.hpp>

#include "service_harness.h"

#include "client/realtime_segment.h"
#include "dataset/volume_io.h"

namespace forcefield::service_test {
namespace {

/// The flood test's bound on the service's resident memory growth while 10× camera-rate frames
/// arrive: its frame buffers are (8 cameras + 2) × the largest frame (160×120×4 B here, 0.8 MiB in
/// all) and ZeroMQ holds at most rcvhwm (2) messages per sender; the rest is allocator slack.
constexpr uint64_t kFloodRssGrowthBoundBytes = 64ull << 20;
/// The bound on growth after the flood's first two seconds (no steady growth: what a leak or an
/// unbounded queue would show), in every build: over the remaining 8 s it fails a growth of
/// 2 MiB/s. The reference is taken after two seconds, not one: the allocators' one-time step
/// (below) happens while the service works through its first flood frames, and under ctest -j2
/// beside another test it integrated 121–133 frames in the 10 s instead of 308–316 and the step fell
/// into the second second (ASan build, CI of 2026-12-25 twice: 357 → 373 and 367 → 383 MiB, flat
/// after), which is not growth.
constexpr uint64_t kFloodRssDriftBoundBytes = 16ull << 20;
constexpr uint64_t kFloodRssWarmUpFrames = 600;  // 2 s at the flood's 300 frames/s

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif
/// Under AddressSanitizer the service runs the flood with quarantine_size_mb=0: the quarantine
/// holds freed memory back from reuse to catch use-after-free, so resident memory then grows with
/// everything freed (measured 150–200 MiB/s during the flood, 10 s to 1.9 GiB), which says
/// nothing about the service. Without it ASan's allocator still makes a one-time step in the
/// flood's first second (separate free lists per size class and thread: measured 65 MiB, flat
/// after), hence its own bound.
constexpr uint64_t kFloodRssGrowthBoundBytesAsan = 128ull << 20;

std::string name_of(const std::string& tag) { return tag + "-" + std::to_string(::getpid()); }

class ServiceFaults : public ::testing::Test {
 protected:
  void SetUp() override {
    dataset_dir_ = work_.path() / "dataset";
    render_dataset(dataset_dir_, runtime_.path(), 6);
    dataset_ = load_tum_dataset(dataset_dir_);
  }
  std::vector<std::string> serve_args(std::vector<std::string> more = {}) const {
    std::vector<std::string> a = test_volume_args();
    for (const char* s : {"--stale-after-ms", "60000"}) a.emplace_back(s);
    a.insert(a.end(), more.begin(), more.end());
    return a;
  }
  std::string ingest_endpoint(const std::string& name) const {
    return "ipc://" + (runtime_.path() / "forcefield" / (name + ".ingest")).string();
  }
  TempDir runtime_{"rt"};
  TempDir work_{"faults"};
  fs::path dataset_dir_;
  TumDataset dataset_;
};

std::vector<std::byte> message_of(const WireFrame& w) {
  std::vector<std::byte> m(protocol::kFrameHeaderBytes + w.pixels.size());
  protocol::encode_frame_header(
      w.header, std::span<std::byte, protocol::kFrameHeaderBytes>(m.data(), protocol::kFrameHeaderBytes));
  std::memcpy(m.data() + protocol::kFrameHeaderBytes, w.pixels.data(), w.pixels.size());
  return m;
}

TEST_F(ServiceFaults, BadMessagesAreRefusedCountedAndChangeNothing) {
  const std::string name = name_of("bad");
  ServiceProcess service(runtime_.path(), name, serve_args({"--max-frame-pixels", "19200"}),
                         work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  stream_all(c, dataset_);
  const fs::path before = work_.path() / "before";
  c.save(before);

  zmq::context_t context;
  zmq::socket_t raw(context, zmq::socket_type::push);
  raw.set(zmq::sockopt::linger, 1000);
  raw.connect(ingest_endpoint(name));
  const WireFrame good = wire_frame(dataset_, 0, false);
  const std::vector<std::byte> valid = message_of(good);
  auto send = [&](std::vector<std::byte> m) { raw.send(zmq::buffer(m.data(), m.size()), zmq::send_flags::none); };
  auto patched = [&](size_t offset, const void* value, size_t bytes) {
    std::vector<std::byte> m = valid;
    std::memcpy(m.data() + offset, value, bytes);
    return m;
  };
  send(std::vector<std::byte>(10, std::byte{0x41}));            // too_short
  send(std::vector<std::byte>(valid.size(), std::byte{0x7f}));  // bad_magic
  const uint16_t version = 3;     // 2 is the version with joints (refused here as bad_joints: none)
  send(patched(4, &version, 2));  // bad_version
  const double fx = 0.0;
  send(patched(56, &fx, 8));  // bad_intrinsics
  const double qx = 0.5;
  send(patched(128, &qx, 8));                                    // bad_pose (non-unit)
  send(std::vector<std::byte>(valid.begin(), valid.end() - 4));  // size_mismatch (truncated)
  // 160×121 = 19 360 px > --max-frame-pixels 19 200, as 16UC1 (2 bytes per pixel: within the
  // transport's bound of 160 + 19 200·4 bytes, so it reaches the decoder and is counted).
  WireFrame big = wire_frame(dataset_, 0, true);
  big.header.height_px = 121;
  big.pixels.resize(big.pixels.size() + 160 * 2);
  send(message_of(big));  // too_large_for_service
  // Over the transport's bound: ZeroMQ drops it (and the connection) before the service sees it.
  WireFrame huge = good;
  huge.header.height_px = 200;
  huge.pixels.resize(size_t{160} * 200 * 4);
  send(message_of(huge));
  // Control plane: not JSON, unknown op, out-of-range parameter (raw requests: the client library
  // would refuse to build them).
  zmq::socket_t req(context, zmq::socket_type::req);
  req.set(zmq::sockopt::rcvtimeo, 30'000);
  req.set(zmq::sockopt::linger, 0);
  req.connect("ipc://" + (runtime_.path() / "forcefield" / (name + ".control")).string());
  for (const std::string bad :
       {"not json", R"({"v":1,"op":"explode"})", R"({"v":1,"op":"set_force_params","params":{"n":4}})"}) {
    req.send(zmq::buffer(bad), zmq::send_flags::none);
    zmq::message_t reply;
    ASSERT_TRUE(req.recv(reply)) << "no reply to " << bad;
    const nlohmann::json j = nlohmann::json::parse(reply.to_string());
    EXPECT_EQ(j["ok"], false) << bad;
    EXPECT_FALSE(j["error"].get<std::string>().empty()) << bad;
  }

  // Every refusal is counted under its reason; nothing was integrated.
  nlohmann::json s;
  const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
  while (std::chrono::steady_clock::now() < deadline) {
    s = c.status();
    if (s["frames"]["received"].get<uint64_t>() >= dataset_.frames.size() + 7) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const nlohmann::json& rejected = s["frames"]["rejected"];
  for (const char* reason : {"too_short", "bad_magic", "bad_version", "bad_intrinsics", "bad_pose", "size_mismatch",
                             "too_large_for_service"}) {
    EXPECT_EQ(rejected.value(reason, 0), 1) << reason << " in " << rejected.dump();
  }
  EXPECT_EQ(s["frames"]["integrated"], dataset_.frames.size());
  EXPECT_EQ(s["control"]["rejected"], 3);
  EXPECT_EQ(s["force_params"]["n"], 3) << "a refused set_force_params changed the parameters";

  EXPECT_EQ(s["frames"]["received"], dataset_.frames.size() + 7)
      << "the over-bound message was not dropped by the transport";
  // The volume is byte for byte what it was, and the service still integrates a good frame.
  const fs::path after = work_.path() / "after";
  c.save(after);
  const VolumeFile a = read_volume_dir(before), b = read_volume_dir(after);
  EXPECT_EQ(a.data.tsdf_m, b.data.tsdf_m);
  EXPECT_EQ(a.data.weight, b.data.weight);
  ASSERT_TRUE(c.send_frame(good.header, good.pixels));
  wait_integrated(c, dataset_.frames.size() + 1);
}

TEST_F(ServiceFaults, AFloodAtTenTimesCameraRateKeepsMemoryBoundedAndResultsComing) {
  // 128³ so that integration cannot keep up with 300 frames/s on lavapipe: the newest frame wins.
  std::vector<std::string> args = serve_args();
  args[1] = "128";
  std::vector<std::string> env;
  if (kAddressSanitizer) {
    const char* inherited = std::getenv("ASAN_OPTIONS");
    env.push_back(std::string("ASAN_OPTIONS=") + (inherited ? std::string(inherited) + ":" : "") +
                  "quarantine_size_mb=0");
  }
  ServiceProcess service(runtime_.path(), name_of("flood"), args, work_.path() / "serve.log", env);
  service.wait_ready();
  client::ServiceClient c = service.client();
  stream_all(c, dataset_);
  const uint64_t rss_start = c.status()["service"]["resident_bytes"].get<uint64_t>();
  const client::RealtimeSet set = c.register_set("probe", std::vector<Eigen::Vector3d>{{0.03, 0.0, 0.1}});

  std::atomic<bool> done{false};
  std::atomic<uint64_t> results{0};
  std::atomic<int64_t> longest_gap_ns{0};
  std::thread poser([&] {
    int64_t last = client::monotonic_now_ns();
    while (!done.load()) {
      const uint64_t seq =
          set.write_pose(Eigen::Vector3d(0.03, 0.0, 0.1), Eigen::Vector4d(0, 0, 0, 1), client::monotonic_now_ns());
      client::Result r;
      if (set.wait_result(seq, 200'000, r)) {
        results.fetch_add(1);
        const int64_t now = client::monotonic_now_ns();
        longest_gap_ns.store(std::max(longest_gap_ns.load(), now - last));
        last = now;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  const WireFrame frame = wire_frame(dataset_, 1, true);
  const auto period = std::chrono::microseconds(1'000'000 / 300);
  auto next = std::chrono::steady_clock::now();
  const auto end = next + std::chrono::seconds(10);
  uint64_t sent = 0, rss_max = rss_start, rss_after_warm_up = 0, rss_max_after_warm_up = 0;
  std::string rss_trace;  // every second, MiB: a bound exceeded by steady growth reads differently from a step
  while (std::chrono::steady_clock::now() < end) {
    WireFrame f = frame;
    f.header.frame_seq = ++sent;
    c.send_frame(f.header, f.pixels);
    if (sent % 100 == 0) {
      const uint64_t rss = c.status()["service"]["resident_bytes"].get<uint64_t>();
      rss_max = std::max(rss_max, rss);
      if (sent == kFloodRssWarmUpFrames) rss_after_warm_up = rss;
      if (sent >= kFloodRssWarmUpFrames) rss_max_after_warm_up = std::max(rss_max_after_warm_up, rss);
      if (sent % 300 == 0) rss_trace += " " + std::to_string(rss >> 20);
    }
    next += period;
    std::this_thread::sleep_until(next);
  }
  done.store(true);
  poser.join();
  // The frames still pending in the mailbox are integrated (or replaced) within a few frame times.
  nlohmann::json s;
  const auto drain_deadline = std::chrono::steady_clock::now() + kServiceWait;
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    s = c.status();
  } while (s["frames"]["received"].get<uint64_t>() !=
               s["frames"]["integrated"].get<uint64_t>() + s["frames"]["dropped"].get<uint64_t>() &&
           std::chrono::steady_clock::now() < drain_deadline);
  const uint64_t received = s["frames"]["received"], integrated = s["frames"]["integrated"],
                 dropped = s["frames"]["dropped"];
  std::printf(
      "flood: %llu sent, %llu received, %llu integrated, %llu dropped; RSS %.1f -> max %.1f MiB; %llu results, "
      "longest gap %.1f ms\n",
      (unsigned long long)sent, (unsigned long long)received, (unsigned long long)integrated,
      (unsigned long long)dropped, double(rss_start) / 1048576.0, double(rss_max) / 1048576.0,
      (unsigned long long)results.load(), double(longest_gap_ns.load()) * 1e-6);
  std::printf("flood: RSS each second (MiB):%s\n", rss_trace.c_str());
  EXPECT_LE(rss_max, rss_start + (kAddressSanitizer ? kFloodRssGrowthBoundBytesAsan : kFloodRssGrowthBoundBytes));
  ASSERT_GT(rss_after_warm_up, 0u) << "fewer than " << kFloodRssWarmUpFrames << " frames were sent";
  EXPECT_LE(rss_max_after_warm_up, rss_after_warm_up + kFloodRssDriftBoundBytes)
      << "resident memory kept growing during the flood";
  // Every frame received is integrated or dropped (newest wins), none lost silently.
  EXPECT_EQ(received, integrated + dropped);
  EXPECT_GT(dropped, 0u) << "integration kept up with 300 frames/s: the flood tested nothing";
  EXPECT_GT(results.load(), 100u);
  EXPECT_LT(longest_gap_ns.load(), int64_t{2'000'000'000}) << "results stalled during the flood";
}

TEST_F(ServiceFaults, ClientsKilledMidMessageOrWhileWritingTheSegmentAndClientsThatNeverRead) {
  const std::string name = name_of("kill");
  ServiceProcess service(runtime_.path(), name, serve_args(), work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  stream_all(c, dataset_);

  // A sender killed while sending 8 MiB frames, and a client that sends a request and a frame's
  // first part and never reads anything (Python's pyzmq, a separate process).
  const fs::path script = work_.path() / "rude.py";
  std::ofstream(script)
      << "import sys, time, zmq\n"
         "ctx = zmq.Context()\n"
         "if sys.argv[1] == 'flood':\n"
         "    s = ctx.socket(zmq.PUSH); s.connect(sys.argv[2])\n"
         "    big = b'FFDF' + bytes(8 * 1024 * 1024)\n"
         "    while True: s.send(big)\n"
         "else:\n"
         "    r = ctx.socket(zmq.REQ); r.connect(sys.argv[2]); r.send(b'{\"v\":1,\"op\":\"status\"}')\n"
         "    time.sleep(60)\n";
  const std::string control = "ipc://" + (runtime_.path() / "forcefield" / (name + ".control")).string();
  const pid_t flood =
      spawn({"/usr/bin/python3", script.string(), "flood", ingest_endpoint(name)}, {}, work_.path() / "flood.log");
  const pid_t silent = spawn({"/usr/bin/python3", script.string(), "silent", control}, {}, work_.path() / "silent.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::kill(flood, SIGKILL);
  ::waitpid(flood, nullptr, 0);

  // A client killed while writing poses into its set as fast as it can (seqlock records cut off
  // mid-write): the set is registered for the child's pid, the mapping shared before fork().
  auto segment = std::make_shared<client::ClientSegment>(c.status()["segment"]["name"].get<std::string>());
  const pid_t writer = ::fork();
  if (writer == 0) {
    // Child: wait until the parent has registered the set for us, then write without end.
    for (;;) {
      for (uint32_t s = 0; s < client::kMaxSets; ++s) {
        client::SetSlot& sl = segment->segment().sets[s];
        if (client::load_atomic(sl.state) == 1 && sl.owner_pid == static_cast<uint32_t>(::getpid())) {
          const client::RealtimeSet rs(segment, s, client::load_atomic(sl.generation));
          for (;;)
            rs.write_pose(Eigen::Vector3d(0.03, 0, 0.1), Eigen::Vector4d(0, 0, 0, 1), client::monotonic_now_ns());
        }
      }
    }
  }
  struct KillOnExit {
    pid_t pid;
    ~KillOnExit() {
      if (pid <= 0) return;  // never kill(-1): that signals every process
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  } writer_guard{writer}, silent_guard{silent};
  const nlohmann::json doomed = c.request(
      {{"v", 1}, {"op", "register_set"}, {"name", "doomed"}, {"points_L", {{0.0, 0.0, 0.0}}}, {"pid", writer}});
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const client::RealtimeSet mine = c.register_set("mine", std::vector<Eigen::Vector3d>{{0.03, 0.0, 0.1}});
  ::kill(writer, SIGKILL);
  ::waitpid(writer, nullptr, 0);
  writer_guard.pid = -1;

  // The service still serves: our set gets results, a frame integrates, and the dead writer's set
  // is freed (its pid no longer exists).
  for (int i = 0; i < 20; ++i) {
    const client::Result r = pose_result(mine, Eigen::Isometry3d(Eigen::Translation3d(0.03, 0.0, 0.1)));
    ASSERT_TRUE(r.ok()) << client::to_string(r.status);
  }
  const WireFrame good = wire_frame(dataset_, 2, false);
  ASSERT_TRUE(c.send_frame(good.header, good.pixels));
  wait_integrated(c, dataset_.frames.size() + 1);
  bool freed = false;
  const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
  while (!freed && std::chrono::steady_clock::now() < deadline) {
    freed = true;
    const nlohmann::json status = c.status();  // kept: the loop below iterates into it
    for (const auto& s : status["sets"]) freed = freed && s["set"] != doomed["set"];
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(freed) << "the killed writer's set was not freed";
  EXPECT_FALSE(service.exited()) << read_file(service.log());
}

TEST_F(ServiceFaults, ASecondServiceOnTheSameNameOrEndpointFailsClearlyAndTheFirstIsUnharmed) {
  const std::string name = name_of("twice");
  const std::string tcp = "tcp://127.0.0.1:" + std::to_string(20000 + ::getpid() % 20000);
  ServiceProcess first(runtime_.path(), name, serve_args({"--control", tcp}), work_.path() / "first.log");
  first.wait_ready();
  const fs::path log2 = work_.path() / "second.log", log3 = work_.path() / "third.log";
  std::vector<std::string> same_name{"serve", "--name", name};
  for (const std::string& a : serve_args()) same_name.push_back(a);
  EXPECT_EQ(run_forcefield(same_name, runtime_.path(), log2), 1);
  EXPECT_NE(read_file(log2).find("another forcefield service already runs under this name"), std::string::npos)
      << read_file(log2);
  std::vector<std::string> same_endpoint{"serve", "--name", name + "-b", "--control", tcp};
  for (const std::string& a : serve_args()) same_endpoint.push_back(a);
  EXPECT_EQ(run_forcefield(same_endpoint, runtime_.path(), log3), 1);
  EXPECT_NE(read_file(log3).find("cannot bind the control plane to " + tcp), std::string::npos) << read_file(log3);
  // The first still answers and integrates.
  ::setenv("XDG_RUNTIME_DIR", runtime_.path().c_str(), 1);
  client::ServiceClientOptions o;
  o.name = name;
  o.control_endpoint = tcp;
  client::ServiceClient c(o);
  stream_all(c, dataset_);
  EXPECT_FALSE(first.exited());
}

TEST_F(ServiceFaults, StaleResultsAndAGoneServiceGiveZeroForce) {
  ServiceProcess service(runtime_.path(), name_of("stale"),
                         {"--resolution", "64", "--size-m", "0.32", "--min-corner-m", "-0.16,-0.16,-0.04",
                          "--truncation-m", "0.03", "--stale-after-ms", "50"},
                         work_.path() / "serve.log");
  service.wait_ready();
  client::ServiceClient c = service.client();
  stream_all(c, dataset_);
  const client::RealtimeSet set = c.register_set("p", std::vector<Eigen::Vector3d>{{0.03, 0.0, 0.095}});
  const client::Result fresh = pose_result(set, Eigen::Isometry3d(Eigen::Translation3d(0.0, 0.0, 0.0)));
  ASSERT_TRUE(fresh.ok());
  ASSERT_GT(fresh.points[0].force_W.norm(), 0.0) << "the probe point should feel the box";
  // A pose stamped 1 s ago: its result is stale, forces zero.
  const uint64_t seq =
      set.write_pose(Eigen::Vector3d::Zero(), Eigen::Vector4d(0, 0, 0, 1), client::monotonic_now_ns() - 1'000'000'000);
  client::Result r;
  set.wait_result(seq, 5'000'000, r);
  EXPECT_EQ(r.status, client::ReadStatus::kStale);
  EXPECT_EQ(r.points[0].force_W.norm(), 0.0);
  EXPECT_EQ(r.force_R.norm(), 0.0);
  // A service killed outright: within the heartbeat bound (1 s) the client says so, zero force.
  ASSERT_TRUE(service.stop_with(SIGKILL).has_value());
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  EXPECT_EQ(set.read_latest(r), client::ReadStatus::kServiceGone);
  EXPECT_EQ(r.force_R.norm(), 0.0);
}

}  // namespace
}  // namespace forcefield::service_test
