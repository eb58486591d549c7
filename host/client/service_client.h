#pragma once
// The client of a running `forcefield serve` over ZeroMQ (docs/protocol.md, docs/client.md): the
// control plane (REQ → the service's REP: status, save, reset, stop, force parameters, set
// registration) and the ingest plane (PUSH → the service's PULL: depth frames). Not real-time:
// requests allocate and wait for the reply; the real-time path is the RealtimeSet that
// register_set returns (realtime_client.h).
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "client/endpoints.h"
#include "client/realtime_client.h"
#include "client/realtime_segment.h"
#include "protocol/frame_message.h"

namespace zmq {
class context_t;
class socket_t;
}  // namespace zmq

namespace forcefield::client {

/// Thread safety: a plain value.
struct ServiceClientOptions {
  /// The service's name; its endpoints default to default_endpoints(name).
  std::string name = std::string(kDefaultServiceName);
  /// Other endpoints than the defaults (then `name` is not used for them, and a client given
  /// both, or the control endpoint with connect_ingest false, never touches the runtime folder).
  std::optional<std::string> control_endpoint;
  std::optional<std::string> ingest_endpoint;
  /// How long a request waits for its reply, milliseconds (≥ 1).
  int reply_timeout_ms = 2000;
  /// Frames the ingest socket queues before send_frame returns false (ZMQ_SNDHWM, ≥ 1).
  int ingest_queue_frames = 2;
  /// Connect the ingest socket at construction (needed only by send_frame; the CLI does not).
  bool connect_ingest = true;
};

/// Requests and frames to one service.
///
/// Every request gets its reply within reply_timeout_ms or throws ClientError{kNoReply} ("no
/// forcefield service answers at <endpoint>: is `forcefield serve` running?"); the REQ socket is
/// then closed and a new one connected, so a lost reply never wedges the client and the next
/// request works once the service answers again. A reply with "ok": false throws
/// ClientError{kRefused} carrying the service's sentence; a reply that is not the protocol's
/// throws ClientError{kBadReply}.
///
/// Thread safety: one thread at a time (ZeroMQ sockets belong to one thread at a time). The
/// RealtimeSets it returns are independent of it: they may be used on other threads (under their
/// own rule) and outlive it.
class ServiceClient {
 public:
  explicit ServiceClient(ServiceClientOptions options = {});
  ~ServiceClient();
  ServiceClient(const ServiceClient&) = delete;
  ServiceClient& operator=(const ServiceClient&) = delete;

  const std::string& control_endpoint() const noexcept { return control_endpoint_; }
  /// Empty while not yet needed (connect_ingest false and no ingest_endpoint given).
  const std::string& ingest_endpoint() const noexcept { return ingest_endpoint_; }

  /// The service's statistics: the whole reply object ({"v": 1, "ok": true, "service": …, …}).
  nlohmann::json status();
  /// Asks the service to write its volume into `dir` (made absolute here: the service's working
  /// folder is not ours). Returns the folder the service reports it wrote.
  std::string save(const std::filesystem::path& dir);
  void reset();
  void stop();
  /// `params`: an object with any of n, step, sigma_samples, min_observed_fraction, f_max.
  void set_force_params(const nlohmann::json& params);

  /// Registers control points fixed in link frame L, with the wrench about R = L · T_L_R, and
  /// returns the view to write poses and read forces with. The request carries this process's
  /// pid (the service frees the set when the process dies). The segment named in the reply is
  /// attached once and kept mapped (again if the service was restarted). Checks the set before
  /// sending (ClientError{kInvalidArgument}): name, 1 … 64 finite points within 10 m, T_L_R rigid.
  RealtimeSet register_set(const std::string& name, std::span<const Eigen::Vector3d> points_L,
                           const Eigen::Matrix4d& T_L_R = Eigen::Matrix4d::Identity());
  /// Frees the set (stop writing poses to `set` first: the slot may go to another client).
  void unregister_set(const RealtimeSet& set);

  /// Sends one depth frame: header (encode_frame_header) + pixels, without blocking. Throws
  /// ClientError{kInvalidArgument} when decode_frame would refuse the message (the reason named;
  /// nothing is sent). Returns false — and counts it in frames_not_sent() — when the ingest queue
  /// (ingest_queue_frames) is full or no service is connected: the service is not keeping up, and
  /// the frame is dropped here rather than queued stale. Just after construction the connection
  /// may not be up yet, so the first frames can return false.
  /// `joints_rad`: the robot's joint positions at the frame's time (radians; metres for a
  /// prismatic joint), for a service that filters the robot's body (`serve --robot`). With joints
  /// the message is version 2 (header.joint_count is set from joints_rad.size()), without version 1.
  bool send_frame(const protocol::FrameHeader& header, std::span<const std::byte> pixels,
                  std::span<const double> joints_rad = {});
  uint64_t frames_sent() const noexcept { return frames_sent_; }
  uint64_t frames_not_sent() const noexcept { return frames_not_sent_; }

  /// Sends one request object as it is (it must carry "v" and "op") and returns the accepted
  /// reply; the typed requests above are built on it.
  nlohmann::json request(const nlohmann::json& request);

 private:
  void connect_control();
  void connect_ingest();
  std::string no_reply_message() const;

  ServiceClientOptions options_;
  std::string control_endpoint_;
  std::string ingest_endpoint_;
  std::unique_ptr<zmq::context_t> context_;
  std::unique_ptr<zmq::socket_t> control_;
  std::unique_ptr<zmq::socket_t> ingest_;
  std::shared_ptr<ClientSegment> segment_;
  uint64_t frames_sent_ = 0;
  uint64_t frames_not_sent_ = 0;
};

}  // namespace forcefield::client
