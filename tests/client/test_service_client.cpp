// The ZeroMQ client (host/client/service_client.h) against a fake service: requests are the
// protocol's JSON, replies become values or typed errors, a missing or lost reply never hangs and
// the next request works, register_set attaches the segment and returns a working RealtimeSet,
// and frames are sent whole, refused before sending when invalid, and dropped (counted) rather
// than queued when nobody takes them.
#include <cmath>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "client/client_error.h"
#include "client/realtime_segment.h"
#include "client/service_client.h"
#include "client_test_support.h"
#include "protocol/frame_message.h"

namespace forcefield::client {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using test::TempDir;
using test::unique_segment_name;

// A control plane that answers with `handler` (std::nullopt: no reply, as a service that lost
// it). A ROUTER socket, so it can leave a request unanswered and still take the next one.
class FakeService {
 public:
  using Handler = std::function<std::optional<std::string>(const json& request)>;
  FakeService(const std::string& endpoint, Handler handler)
      : socket_(context_, zmq::socket_type::router), handler_(std::move(handler)) {
    socket_.set(zmq::sockopt::linger, 0);
    socket_.bind(endpoint);
    thread_ = std::thread([this] { run(); });
  }
  ~FakeService() {
    stop_ = true;
    thread_.join();
  }
  std::vector<json> requests() const {
    const std::lock_guard lock(mutex_);
    return requests_;
  }

 private:
  void run() {
    while (!stop_) {
      zmq::pollitem_t items[] = {{socket_.handle(), 0, ZMQ_POLLIN, 0}};
      zmq::poll(items, 1, std::chrono::milliseconds(10));
      if ((items[0].revents & ZMQ_POLLIN) == 0) continue;
      std::vector<zmq::message_t> parts;
      if (!zmq::recv_multipart(socket_, std::back_inserter(parts))) continue;
      const json request = json::parse(parts.back().to_string_view(), nullptr, false);
      {
        const std::lock_guard lock(mutex_);
        requests_.push_back(request);
      }
      const std::optional<std::string> reply = handler_(request);
      if (!reply) continue;
      // [identity, empty delimiter, reply]
      socket_.send(parts.front(), zmq::send_flags::sndmore);
      socket_.send(zmq::message_t(), zmq::send_flags::sndmore);
      socket_.send(zmq::buffer(*reply), zmq::send_flags::none);
    }
  }

  zmq::context_t context_{1};
  zmq::socket_t socket_;
  Handler handler_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mutex_;
  std::vector<json> requests_;
};

class ServiceClientTest : public ::testing::Test {
 protected:
  ServiceClientOptions options(int timeout_ms = 2000) const {
    ServiceClientOptions o;
    o.control_endpoint = control_;
    o.ingest_endpoint = ingest_;
    o.reply_timeout_ms = timeout_ms;
    return o;
  }
  TempDir dir_;
  std::string control_ = "ipc://" + (dir_.path() / "fake.control").string();
  std::string ingest_ = "ipc://" + (dir_.path() / "fake.ingest").string();
};

// A one-point set that occupies a slot, so that the set under test is not slot 0.
SetRegistration placeholder_set() {
  SetRegistration r;
  r.name = "placeholder";
  r.points_L = {Eigen::Vector3d::Zero()};
  return r;
}

ClientError error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ClientError& e) {
    return e;
  }
  ADD_FAILURE() << "no ClientError thrown";
  return ClientError(ClientFailure::kSystem, "none");
}

TEST_F(ServiceClientTest, StatusSendsTheProtocolsRequestAndReturnsTheReply) {
  FakeService fake(control_, [](const json&) {
    return json{{"v", 1}, {"ok", true}, {"service", {{"pid", 42}, {"name", "default"}}}}.dump();
  });
  ServiceClient client(options());
  const json status = client.status();
  EXPECT_EQ(status["service"]["pid"], 42);
  ASSERT_EQ(fake.requests().size(), 1u);
  EXPECT_EQ(fake.requests()[0], (json{{"v", 1}, {"op", "status"}}));
}

TEST_F(ServiceClientTest, EachOperationSendsExactlyItsFields) {
  FakeService fake(control_, [](const json& r) {
    json reply{{"v", 1}, {"ok", true}};
    if (r.value("op", "") == "save") reply["dir"] = r["dir"];
    return reply.dump();
  });
  ServiceClient client(options());
  client.reset();
  client.stop();
  client.set_force_params({{"n", 7}, {"step", 2}});
  const std::string written = client.save("relative/volume");
  const std::string absolute = (std::filesystem::current_path() / "relative/volume").string();
  EXPECT_EQ(written, absolute) << "a relative folder is made absolute: the service's working folder is not ours";
  const std::vector<json> r = fake.requests();
  ASSERT_EQ(r.size(), 4u);
  EXPECT_EQ(r[0], (json{{"v", 1}, {"op", "reset"}}));
  EXPECT_EQ(r[1], (json{{"v", 1}, {"op", "stop"}}));
  EXPECT_EQ(r[2], (json{{"v", 1}, {"op", "set_force_params"}, {"params", {{"n", 7}, {"step", 2}}}}));
  EXPECT_EQ(r[3], (json{{"v", 1}, {"op", "save"}, {"dir", absolute}}));
  EXPECT_EQ(error_of([&] { client.set_force_params(json::array()); }).failure(), ClientFailure::kInvalidArgument);
}

TEST_F(ServiceClientTest, ARefusalIsATypedErrorCarryingTheServicesSentence) {
  FakeService fake(control_, [](const json&) {
    return json{{"v", 1}, {"ok", false}, {"error", "params.n must be odd, got 4"}}.dump();
  });
  ServiceClient client(options());
  const ClientError e = error_of([&] { client.set_force_params({{"n", 4}}); });
  EXPECT_EQ(e.failure(), ClientFailure::kRefused);
  EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(e.service_sentence(), "params.n must be odd, got 4");
  EXPECT_EQ(std::string(e.what()), "the service refused 'set_force_params': params.n must be odd, got 4");
}

TEST_F(ServiceClientTest, NoServiceIsANoReplyErrorWithTheClearSentenceWithinTheTimeout) {
  ServiceClient client(options(100));
  const auto t0 = std::chrono::steady_clock::now();
  const ClientError e = error_of([&] { client.status(); });
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 10s);
  EXPECT_EQ(e.failure(), ClientFailure::kNoReply);
  EXPECT_EQ(e.code(), ErrorCode::kTimeout);
  const std::string m = e.what();
  EXPECT_EQ(m.rfind("no forcefield service answers at " + control_ + ": is `forcefield serve` running?", 0), 0u) << m;
  EXPECT_NE(m.find("no reply within 100 ms"), std::string::npos) << m;
  EXPECT_NE(m.find("does not exist"), std::string::npos) << m;
  // A second request times out the same way (the socket was recreated, not left expecting a reply).
  EXPECT_EQ(error_of([&] { client.status(); }).failure(), ClientFailure::kNoReply);
}

TEST_F(ServiceClientTest, ALostReplyRecreatesTheSocketAndTheNextRequestWorks) {
  std::atomic<int> seen{0};
  FakeService fake(control_, [&](const json&) -> std::optional<std::string> {
    if (seen.fetch_add(1) == 0) return std::nullopt;  // the first reply is lost
    return json{{"v", 1}, {"ok", true}}.dump();
  });
  ServiceClient client(options(200));
  EXPECT_EQ(error_of([&] { client.status(); }).failure(), ClientFailure::kNoReply);
  // A REQ socket still waiting for the lost reply would refuse to send (EFSM): this one works.
  EXPECT_NO_THROW(client.status());
  EXPECT_NO_THROW(client.reset());
  EXPECT_EQ(fake.requests().size(), 3u);
}

TEST_F(ServiceClientTest, RepliesOutsideTheProtocolAreBadReplies) {
  std::atomic<int> n{0};
  const std::vector<std::string> replies{"not json", "[1]", R"({"v":2,"ok":true})", R"({"v":1})",
                                         R"({"v":1,"ok":"yes"})"};
  FakeService fake(control_, [&](const json&) { return replies[static_cast<size_t>(n.fetch_add(1))]; });
  ServiceClient client(options());
  for (size_t i = 0; i < replies.size(); ++i) {
    EXPECT_EQ(error_of([&] { client.status(); }).failure(), ClientFailure::kBadReply) << replies[i];
  }
}

TEST_F(ServiceClientTest, RegisterSetAttachesTheSegmentAndReturnsAWorkingRealtimeSet) {
  const std::string segment_name = unique_segment_name();
  ServiceSegment svc(segment_name, 60'000'000'000);
  svc.set_state(ServiceState::kServing);
  std::mutex svc_mutex;  // the fake's thread and this one share svc
  FakeService fake(control_, [&](const json& r) {
    const std::lock_guard lock(svc_mutex);
    if (r.value("op", "") == "unregister_set") {
      svc.free_set(r["set"].get<uint32_t>(), r["generation"].get<uint32_t>());
      return json{{"v", 1}, {"ok", true}}.dump();
    }
    SetRegistration reg;
    reg.name = r["name"].get<std::string>();
    for (const auto& p : r["points_L"])
      reg.points_L.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    reg.owner_pid = r["pid"].get<uint32_t>();
    svc.assign_set(placeholder_set());  // take slot 0, so the client's set is slot 1
    const auto a = svc.assign_set(reg);
    return json{{"v", 1}, {"ok", true}, {"set", a->set}, {"generation", a->generation}, {"segment", segment_name}}
        .dump();
  });
  ServiceClient client(options());
  const std::vector<Eigen::Vector3d> points{{0, 0, 0.1}, {0, 0.05, 0.1}};
  Eigen::Matrix4d T_L_R = Eigen::Matrix4d::Identity();
  T_L_R(2, 3) = 0.107;
  const RealtimeSet set = client.register_set("link7", points, T_L_R);
  ASSERT_TRUE(set.valid());
  EXPECT_EQ(set.set(), 1u);
  EXPECT_EQ(set.generation(), 1u);
  EXPECT_TRUE(set.registered());
  const json sent = fake.requests().at(0);
  EXPECT_EQ(sent["op"], "register_set");
  EXPECT_EQ(sent["name"], "link7");
  EXPECT_EQ(sent["points_L"], (json{{0.0, 0.0, 0.1}, {0.0, 0.05, 0.1}}));
  EXPECT_EQ(sent["T_L_R"]["t"], (json{0.0, 0.0, 0.107}));
  EXPECT_EQ(sent["T_L_R"]["q"], (json{0.0, 0.0, 0.0, 1.0}));
  EXPECT_EQ(sent["pid"], ::getpid());
  EXPECT_EQ(sent.size(), 6u) << sent.dump();

  // The pose reaches the service; the service's result reaches the client.
  const int64_t stamp_ns = monotonic_now_ns();
  const uint64_t seq = set.write_pose(Eigen::Vector3d(0.5, 0, 0.3), Eigen::Vector4d(0, 0, 0, 1), stamp_ns);
  {
    const std::lock_guard lock(svc_mutex);
    std::array<PosePayload, kMaxSets> poses{};
    ASSERT_EQ(svc.read_new_poses(poses), SetMask{1} << 1);
    EXPECT_EQ(poses[1].pose_seq, seq);
    EXPECT_EQ(poses[1].t_W_L, (std::array<double, 3>{0.5, 0, 0.3}));
    ResultPayload res{};
    res.pose_seq = seq;
    res.pose_stamp_ns = stamp_ns;
    res.generation = 1;
    res.point_count = 2;
    res.force_R = {0, 0, -3};
    ASSERT_TRUE(svc.publish_result(1, res));
  }
  Result r;
  ASSERT_TRUE(set.wait_result(seq, 10'000'000, r));
  EXPECT_EQ(r.force_R, Eigen::Vector3d(0, 0, -3));

  // A second set uses the same mapping.
  const RealtimeSet second = client.register_set("link6", points);
  EXPECT_EQ(second.segment(), set.segment());
  client.unregister_set(set);
  EXPECT_EQ(fake.requests().back(), (json{{"v", 1}, {"op", "unregister_set"}, {"set", 1}, {"generation", 1}}));
  EXPECT_FALSE(set.registered());
  EXPECT_EQ(set.read_latest(r), ReadStatus::kSetGone);
}

TEST_F(ServiceClientTest, RegisterSetChecksTheSetBeforeSendingAndTheReplyAfter) {
  std::atomic<int> n{0};
  FakeService fake(control_, [&](const json&) {
    // First a reply without a segment, then one naming a segment that does not exist.
    if (n.fetch_add(1) == 0) return json{{"v", 1}, {"ok", true}, {"set", 0}, {"generation", 1}}.dump();
    return json{{"v", 1}, {"ok", true}, {"set", 0}, {"generation", 1}, {"segment", "/ff-test-none"}}.dump();
  });
  ServiceClient client(options());
  const std::vector<Eigen::Vector3d> one{{0, 0, 0}};
  const std::vector<Eigen::Vector3d> none;
  const std::vector<Eigen::Vector3d> too_many(65, Eigen::Vector3d::Zero());
  const std::vector<Eigen::Vector3d> far{{0, 0, 11}};
  EXPECT_EQ(error_of([&] { client.register_set("link7", none); }).failure(), ClientFailure::kInvalidArgument);
  EXPECT_EQ(error_of([&] { client.register_set("link7", too_many); }).failure(), ClientFailure::kInvalidArgument);
  EXPECT_EQ(error_of([&] { client.register_set("link7", far); }).failure(), ClientFailure::kInvalidArgument);
  EXPECT_EQ(error_of([&] { client.register_set("link 7", one); }).failure(), ClientFailure::kInvalidArgument);
  Eigen::Matrix4d sheared = Eigen::Matrix4d::Identity();
  sheared(0, 1) = 0.5;
  const ClientError e = error_of([&] { client.register_set("link7", one, sheared); });
  EXPECT_NE(std::string(e.what()).find("T_L_R"), std::string::npos) << e.what();
  EXPECT_TRUE(fake.requests().empty()) << "nothing invalid was sent";
  EXPECT_EQ(error_of([&] { client.register_set("link7", one); }).failure(), ClientFailure::kBadReply);
  const ClientError missing = error_of([&] { client.register_set("link7", one); });
  EXPECT_NE(std::string(missing.what()).find("/ff-test-none"), std::string::npos) << missing.what();
}

protocol::FrameHeader frame_header(uint32_t width, uint32_t height) {
  protocol::FrameHeader h;
  h.encoding = protocol::DepthEncoding::k16UC1;
  h.frame_seq = 7;
  h.stamp_ns = 123;
  h.width_px = width;
  h.height_px = height;
  h.depth_scale = 1000;
  h.fx_px = h.fy_px = 500;
  h.cx_px = (width - 1) / 2.0;
  h.cy_px = (height - 1) / 2.0;
  h.min_depth_m = 0.1;
  h.max_depth_m = 4;
  return h;
}

TEST_F(ServiceClientTest, FramesArriveWholeAndInvalidOnesAreRefusedBeforeSending) {
  zmq::context_t context(1);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.set(zmq::sockopt::linger, 0);
  pull.set(zmq::sockopt::rcvtimeo, 10'000);
  pull.bind(ingest_);
  ServiceClient client(options());
  const protocol::FrameHeader h = frame_header(4, 3);
  std::vector<uint16_t> raw{0, 500, 1000, 1500, 2000, 2500, 0, 65535, 1, 2, 3, 4};
  const auto pixels = std::as_bytes(std::span(raw));
  // The connection comes up asynchronously: until then a frame is dropped, not queued.
  ASSERT_TRUE(test::wait_until([&] { return client.send_frame(h, pixels); }, 20s));
  zmq::message_t message;
  ASSERT_TRUE(pull.recv(message));
  const protocol::DecodeFrameResult d =
      protocol::decode_frame(std::span(static_cast<const std::byte*>(message.data()), message.size()));
  ASSERT_TRUE(d.ok()) << d.detail;
  EXPECT_EQ(d.frame.header.frame_seq, 7u);
  ASSERT_EQ(d.frame.pixels.size(), pixels.size());
  EXPECT_EQ(std::memcmp(d.frame.pixels.data(), pixels.data(), pixels.size()), 0);
  EXPECT_EQ(client.frames_sent(), 1u);

  const uint64_t not_sent = client.frames_not_sent();
  ClientError e = error_of([&] { client.send_frame(h, pixels.first(10)); });
  EXPECT_EQ(e.failure(), ClientFailure::kInvalidArgument);
  EXPECT_NE(std::string(e.what()).find("10 pixel bytes for a 4 x 3 16UC1 frame, which needs 24"), std::string::npos)
      << e.what();
  protocol::FrameHeader bad = h;
  bad.fx_px = 0;
  e = error_of([&] { client.send_frame(bad, pixels); });
  EXPECT_NE(std::string(e.what()).find("bad_intrinsics"), std::string::npos) << e.what();
  EXPECT_EQ(client.frames_sent(), 1u);
  EXPECT_EQ(client.frames_not_sent(), not_sent) << "refused frames are errors, not drops";

  // With the joint state: a version-2 message whose joints and pixels decode as sent.
  const std::vector<double> q{0.1, -0.7, 0.2, -2.3, 0.0, 1.6, 0.8};
  ASSERT_TRUE(client.send_frame(h, pixels, q));
  ASSERT_TRUE(pull.recv(message));
  const protocol::DecodeFrameResult dj =
      protocol::decode_frame(std::span(static_cast<const std::byte*>(message.data()), message.size()));
  ASSERT_TRUE(dj.ok()) << dj.detail;
  std::vector<double> got;
  protocol::decode_joints(dj.frame, got);
  EXPECT_EQ(got, q);
  EXPECT_EQ(std::memcmp(dj.frame.pixels.data(), pixels.data(), pixels.size()), 0);
  std::vector<double> nan_q = q;
  nan_q[2] = std::nan("");
  e = error_of([&] { client.send_frame(h, pixels, nan_q); });
  EXPECT_NE(std::string(e.what()).find("bad_joints"), std::string::npos) << e.what();
  e = error_of([&] { client.send_frame(h, pixels, std::vector<double>(33, 0.0)); });
  EXPECT_NE(std::string(e.what()).find("33 joint positions"), std::string::npos) << e.what();
  EXPECT_EQ(client.frames_sent(), 2u);
}

TEST_F(ServiceClientTest, WithNoServiceOrAFullQueueFramesAreDroppedAndCounted) {
  {
    ServiceClient client(options());
    const protocol::FrameHeader h = frame_header(4, 3);
    const std::vector<uint16_t> raw(12, 1000);
    EXPECT_FALSE(client.send_frame(h, std::as_bytes(std::span(raw))));
    EXPECT_EQ(client.frames_not_sent(), 1u);
  }
  // A service that takes no frames: after a few the queue is full and sending does not block.
  zmq::context_t context(1);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.set(zmq::sockopt::linger, 0);
  pull.set(zmq::sockopt::rcvhwm, 1);
  pull.set(zmq::sockopt::rcvbuf, 64 * 1024);
  pull.bind(ingest_);
  ServiceClientOptions o = options();
  o.ingest_queue_frames = 1;
  ServiceClient client(o);
  const protocol::FrameHeader h = frame_header(1024, 512);  // 1 MiB of pixels
  const std::vector<uint16_t> raw(1024 * 512, 1000);
  const auto pixels = std::as_bytes(std::span(raw));
  ASSERT_TRUE(test::wait_until([&] { return client.send_frame(h, pixels); }, 20s));
  const auto t0 = std::chrono::steady_clock::now();
  bool dropped = false;
  for (int i = 0; i < 1000 && !dropped; ++i) dropped = !client.send_frame(h, pixels);
  EXPECT_TRUE(dropped);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 20s);
  EXPECT_GE(client.frames_not_sent(), 1u);
}

}  // namespace
}  // namespace forcefield::client
