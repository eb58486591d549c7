#include "client/service_client.h"

#include <unistd.h>

#include <cstring>
#include <string_view>
#include <system_error>
#include <utility>

#include <Eigen/Geometry>
#include <zmq.hpp>

#include "client/client_error.h"
#include "forcefield/camera.h"
#include "forcefield/error.h"

namespace forcefield::client {
namespace {

// A reply is JSON the service wrote; this bounds what a confused peer can make us buffer.
constexpr int64_t kMaxReplyBytes = 16 << 20;

std::string op_of(const nlohmann::json& request) {
  if (request.is_object()) {
    const auto it = request.find("op");
    if (it != request.end() && it->is_string()) return it->get<std::string>();
  }
  return "?";
}

nlohmann::json vector_json(const Eigen::Ref<const Eigen::VectorXd>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

// An unsigned integer field of a reply within [min, max], else ClientError{kBadReply}.
uint64_t reply_uint(const nlohmann::json& reply, const char* field, uint64_t min, uint64_t max, const std::string& op) {
  const auto it = reply.find(field);
  if (it == reply.end() || !it->is_number_integer() ||
      (it->is_number_integer() && !it->is_number_unsigned() && it->get<int64_t>() < 0)) {
    throw ClientError(ClientFailure::kBadReply,
                      "the reply to '" + op + "' has no non-negative integer field '" + field + "'");
  }
  const uint64_t value = it->get<uint64_t>();
  if (value < min || value > max) {
    throw ClientError(ClientFailure::kBadReply, "the reply to '" + op + "' has " + field + " = " +
                                                    std::to_string(value) + ", outside [" + std::to_string(min) + ", " +
                                                    std::to_string(max) + "]");
  }
  return value;
}

}  // namespace

ServiceClient::ServiceClient(ServiceClientOptions options) : options_(std::move(options)) {
  if (options_.reply_timeout_ms < 1) {
    throw ClientError(ClientFailure::kInvalidArgument,
                      "reply_timeout_ms = " + std::to_string(options_.reply_timeout_ms) + "; it must be at least 1");
  }
  if (options_.ingest_queue_frames < 1) {
    throw ClientError(
        ClientFailure::kInvalidArgument,
        "ingest_queue_frames = " + std::to_string(options_.ingest_queue_frames) + "; it must be at least 1");
  }
  // The defaults only for what is not given (they create and check the runtime folder); the
  // ingest endpoint not before it is needed.
  if (!options_.control_endpoint || (!options_.ingest_endpoint && options_.connect_ingest)) {
    const ServiceEndpoints defaults = default_endpoints(options_.name);
    control_endpoint_ = options_.control_endpoint.value_or(defaults.control);
    ingest_endpoint_ = options_.ingest_endpoint.value_or(defaults.ingest);
  } else {
    control_endpoint_ = *options_.control_endpoint;
    ingest_endpoint_ = options_.ingest_endpoint.value_or("");
  }
  context_ = std::make_unique<zmq::context_t>(1);
  connect_control();
  if (options_.connect_ingest) connect_ingest();
}

ServiceClient::~ServiceClient() = default;

void ServiceClient::connect_control() {
  control_.reset();
  try {
    auto socket = std::make_unique<zmq::socket_t>(*context_, zmq::socket_type::req);
    socket->set(zmq::sockopt::linger, 0);
    socket->set(zmq::sockopt::rcvtimeo, options_.reply_timeout_ms);
    socket->set(zmq::sockopt::sndtimeo, options_.reply_timeout_ms);
    socket->set(zmq::sockopt::maxmsgsize, kMaxReplyBytes);
    socket->connect(control_endpoint_);
    control_ = std::move(socket);
  } catch (const zmq::error_t& e) {
    throw ClientError(ClientFailure::kBadAddress,
                      "cannot connect to the control endpoint '" + control_endpoint_ + "': " + e.what());
  }
}

void ServiceClient::connect_ingest() {
  if (ingest_endpoint_.empty()) ingest_endpoint_ = default_endpoints(options_.name).ingest;
  try {
    auto socket = std::make_unique<zmq::socket_t>(*context_, zmq::socket_type::push);
    socket->set(zmq::sockopt::linger, 0);  // unsent frames are dropped at close, never waited for
    socket->set(zmq::sockopt::sndhwm, options_.ingest_queue_frames);
    socket->set(zmq::sockopt::immediate, 1);  // no queue towards a service that is not connected
    socket->connect(ingest_endpoint_);
    ingest_ = std::move(socket);
  } catch (const zmq::error_t& e) {
    throw ClientError(ClientFailure::kBadAddress,
                      "cannot connect to the ingest endpoint '" + ingest_endpoint_ + "': " + e.what());
  }
}

std::string ServiceClient::no_reply_message() const {
  std::string message = "no forcefield service answers at " + control_endpoint_ +
                        ": is `forcefield serve` running? (no reply within " +
                        std::to_string(options_.reply_timeout_ms) + " ms";
  if (control_endpoint_.rfind("ipc://", 0) == 0) {
    std::error_code ec;
    const std::filesystem::path path = control_endpoint_.substr(6);
    if (!std::filesystem::exists(path, ec)) message += "; " + path.string() + " does not exist";
  }
  return message + ")";
}

nlohmann::json ServiceClient::request(const nlohmann::json& request) {
  const std::string op = op_of(request);
  const std::string text = request.dump();
  if (!control_) connect_control();
  zmq::message_t reply;
  try {
    // A REQ socket that lost its reply expects a receive forever: drop it and connect a new one.
    if (!control_->send(zmq::buffer(text), zmq::send_flags::none) || !control_->recv(reply, zmq::recv_flags::none)) {
      connect_control();
      throw ClientError(ClientFailure::kNoReply, no_reply_message());
    }
  } catch (const zmq::error_t& e) {
    control_.reset();
    throw ClientError(ClientFailure::kSystem, "request '" + op + "' to " + control_endpoint_ + " failed: " + e.what());
  }
  nlohmann::json answer;
  try {
    answer = nlohmann::json::parse(reply.to_string_view());
  } catch (const nlohmann::json::exception&) {
    throw ClientError(ClientFailure::kBadReply, "the reply to '" + op + "' from " + control_endpoint_ +
                                                    " is not JSON (" + std::to_string(reply.size()) + " bytes)");
  }
  if (!answer.is_object()) {
    throw ClientError(ClientFailure::kBadReply, "the reply to '" + op + "' is not a JSON object");
  }
  const auto v = answer.find("v");
  if (v == answer.end() || !v->is_number_integer() || v->get<int64_t>() != 1) {
    throw ClientError(ClientFailure::kBadReply,
                      "the reply to '" + op + "' does not carry \"v\": 1 (a service of another protocol version?)");
  }
  const auto ok = answer.find("ok");
  if (ok == answer.end() || !ok->is_boolean()) {
    throw ClientError(ClientFailure::kBadReply, "the reply to '" + op + "' has no boolean field 'ok'");
  }
  if (!ok->get<bool>()) {
    const auto error = answer.find("error");
    const std::string sentence =
        error != answer.end() && error->is_string() ? error->get<std::string>() : "(the reply gives no reason)";
    throw ClientError(ClientFailure::kRefused, "the service refused '" + op + "': " + sentence, sentence);
  }
  return answer;
}

nlohmann::json ServiceClient::status() { return request({{"v", 1}, {"op", "status"}}); }

std::string ServiceClient::save(const std::filesystem::path& dir) {
  if (dir.empty()) throw ClientError(ClientFailure::kInvalidArgument, "save: the folder is empty");
  const std::string absolute = std::filesystem::absolute(dir).lexically_normal().string();
  const nlohmann::json reply = request({{"v", 1}, {"op", "save"}, {"dir", absolute}});
  const auto it = reply.find("dir");
  return it != reply.end() && it->is_string() ? it->get<std::string>() : absolute;
}

void ServiceClient::reset() { request({{"v", 1}, {"op", "reset"}}); }

void ServiceClient::stop() { request({{"v", 1}, {"op", "stop"}}); }

void ServiceClient::set_force_params(const nlohmann::json& params) {
  if (!params.is_object()) {
    throw ClientError(ClientFailure::kInvalidArgument, "set_force_params: params must be a JSON object");
  }
  request({{"v", 1}, {"op", "set_force_params"}, {"params", params}});
}

RealtimeSet ServiceClient::register_set(const std::string& name, std::span<const Eigen::Vector3d> points_L,
                                        const Eigen::Matrix4d& T_L_R) {
  try {
    validate_pose(T_L_R);
  } catch (const Error& e) {
    throw ClientError(ClientFailure::kInvalidArgument, "set '" + name + "': T_L_R: " + e.what());
  }
  SetRegistration r;
  r.name = name;
  r.points_L.assign(points_L.begin(), points_L.end());
  r.t_L_R_m = T_L_R.block<3, 1>(0, 3);
  r.q_L_R_xyzw = Eigen::Quaterniond(Eigen::Matrix3d(T_L_R.block<3, 3>(0, 0))).normalized().coeffs();  // x, y, z, w
  r.owner_pid = static_cast<uint32_t>(::getpid());
  validate_registration(r);

  nlohmann::json points = nlohmann::json::array();
  for (const Eigen::Vector3d& p : r.points_L) points.push_back(vector_json(p));
  const nlohmann::json reply = request({{"v", 1},
                                        {"op", "register_set"},
                                        {"name", r.name},
                                        {"points_L", points},
                                        {"T_L_R", {{"t", vector_json(r.t_L_R_m)}, {"q", vector_json(r.q_L_R_xyzw)}}},
                                        {"pid", r.owner_pid}});
  const auto set = static_cast<uint32_t>(reply_uint(reply, "set", 0, kMaxSets - 1, "register_set"));
  const auto generation = static_cast<uint32_t>(reply_uint(reply, "generation", 1, UINT32_MAX, "register_set"));
  const auto segment = reply.find("segment");
  if (segment == reply.end() || !segment->is_string()) {
    throw ClientError(ClientFailure::kBadReply, "the reply to 'register_set' has no string field 'segment'");
  }
  const std::string segment_name = segment->get<std::string>();
  // Attach once; again when the name differs or the mapped segment does not hold the new
  // registration (the service was restarted and made a new segment under the same name).
  if (!segment_ || segment_->name() != segment_name || !RealtimeSet(segment_, set, generation).registered()) {
    segment_ = std::make_shared<ClientSegment>(segment_name);
  }
  RealtimeSet view(segment_, set, generation);
  if (!view.registered()) {
    throw ClientError(ClientFailure::kBadReply, "the service assigned set " + std::to_string(set) + " generation " +
                                                    std::to_string(generation) + ", but slot " + std::to_string(set) +
                                                    " of " + segment_name + " does not hold it");
  }
  return view;
}

void ServiceClient::unregister_set(const RealtimeSet& set) {
  if (!set.valid()) throw ClientError(ClientFailure::kInvalidArgument, "unregister_set: an empty RealtimeSet");
  request({{"v", 1}, {"op", "unregister_set"}, {"set", set.set()}, {"generation", set.generation()}});
}

bool ServiceClient::send_frame(const protocol::FrameHeader& header_in, std::span<const std::byte> pixels,
                               std::span<const double> joints_rad) {
  if (joints_rad.size() > protocol::kMaxFrameJoints) {
    throw ClientError(ClientFailure::kInvalidArgument, "send_frame: " + std::to_string(joints_rad.size()) +
                                                           " joint positions (at most " +
                                                           std::to_string(protocol::kMaxFrameJoints) + ")");
  }
  protocol::FrameHeader header = header_in;
  header.joint_count = static_cast<uint32_t>(joints_rad.size());
  // The size first (overflow-free), so a wrong span never makes us allocate for it.
  const uint64_t expected =
      uint64_t{header.width_px} * header.height_px * (header.encoding == protocol::DepthEncoding::k16UC1 ? 2 : 4);
  if (pixels.size() != expected) {
    throw ClientError(ClientFailure::kInvalidArgument,
                      "send_frame: " + std::to_string(pixels.size()) + " pixel bytes for a " +
                          std::to_string(header.width_px) + " x " + std::to_string(header.height_px) + " " +
                          protocol::to_string(header.encoding) + " frame, which needs " + std::to_string(expected));
  }
  const size_t joint_bytes = 8 * joints_rad.size();
  const size_t bytes = protocol::kFrameHeaderBytes + joint_bytes + pixels.size();
  zmq::message_t message(bytes);
  auto* data = static_cast<std::byte*>(message.data());
  protocol::encode_frame_header(header,
                                std::span<std::byte, protocol::kFrameHeaderBytes>(data, protocol::kFrameHeaderBytes));
  protocol::encode_joints(joints_rad, std::span<std::byte>(data + protocol::kFrameHeaderBytes, joint_bytes));
  if (!pixels.empty()) std::memcpy(data + protocol::kFrameHeaderBytes + joint_bytes, pixels.data(), pixels.size());
  const protocol::DecodeFrameResult check = protocol::decode_frame(std::span<const std::byte>(data, bytes));
  if (!check.ok()) {
    throw ClientError(ClientFailure::kInvalidArgument,
                      std::string("send_frame: the service would refuse this frame (") +
                          protocol::to_string(check.reason) + "): " + check.detail);
  }
  if (!ingest_) connect_ingest();
  bool sent = false;
  try {
    sent = ingest_->send(message, zmq::send_flags::dontwait).has_value();
  } catch (const zmq::error_t& e) {
    throw ClientError(ClientFailure::kSystem, "send_frame to " + ingest_endpoint_ + " failed: " + e.what());
  }
  ++(sent ? frames_sent_ : frames_not_sent_);
  return sent;
}

}  // namespace forcefield::client
