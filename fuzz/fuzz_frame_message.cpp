// libFuzzer target of the ingest plane's frame decoder (host/protocol/frame_message.h): any bytes
// are either rejected with a reason or decode to a frame whose invariants hold; decoding the joints
// and the depth of a valid frame reads exactly its joint and pixel bytes.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "protocol/frame_message.h"

using namespace forcefield;
using namespace forcefield::protocol;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto bytes = std::as_bytes(std::span<const uint8_t>(data, size));
  const DecodeFrameResult r = decode_frame(bytes);
  if (!r.ok()) {
    if (r.detail.empty() || r.reason == RejectReason::kNone || r.reason >= RejectReason::kCount) __builtin_trap();
    return 0;
  }
  const FrameHeader& h = r.frame.header;
  const uint64_t pixels = uint64_t{h.width_px} * h.height_px;
  if (pixels == 0 || pixels > kMaxFramePixels) __builtin_trap();
  if (r.frame.pixels.size() != pixels * bytes_per_pixel(h.encoding)) __builtin_trap();
  if (h.joint_count > kMaxFrameJoints || r.frame.joints.size() != 8 * size_t{h.joint_count}) __builtin_trap();
  if (r.frame.joints.data() != bytes.data() + kFrameHeaderBytes) __builtin_trap();
  if (r.frame.pixels.data() != bytes.data() + kFrameHeaderBytes + r.frame.joints.size()) __builtin_trap();
  if (frame_message_bytes(h) != size) __builtin_trap();
  static std::vector<double> q;  // reused like the service's buffers
  decode_joints(r.frame, q);
  for (const double v : q) {
    if (!(std::abs(v) <= kMaxJointAbs)) __builtin_trap();
  }
  static DepthImage depth;
  decode_depth_m(r.frame, depth);
  for (const float d : depth.depth_m) {
    // Metres ≥ 0; +inf (nothing within range) only from a float frame.
    if (!(d >= 0.0f) || (std::isinf(d) && h.encoding != DepthEncoding::k32FC1)) __builtin_trap();
  }
  const Eigen::Matrix4d T_W_C = pose_of(h);
  const Eigen::Matrix3d R = T_W_C.topLeftCorner<3, 3>();
  if (!((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-9)) __builtin_trap();
  validate(intrinsics_of(h));  // throws if the decoder let bad intrinsics through (libFuzzer reports it)
  return 0;
}
