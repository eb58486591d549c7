// libFuzzer target of the ingest plane's frame decoder (host/protocol/frame_message.h): any bytes
// are either rejected with a reason or decode to a frame whose invariants hold; decoding the depth
// of a valid frame reads exactly its pixels.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>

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
  if (r.frame.pixels.data() != bytes.data() + kFrameHeaderBytes) __builtin_trap();
  static DepthImage depth;  // reused like the service's buffers
  decode_depth_m(r.frame, depth);
  for (const float d : depth.depth_m) {
    if (!(std::isfinite(d) && d >= 0.0f)) __builtin_trap();
  }
  const Eigen::Matrix4d T_W_C = pose_of(h);
  const Eigen::Matrix3d R = T_W_C.topLeftCorner<3, 3>();
  if (!((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-9)) __builtin_trap();
  validate(intrinsics_of(h));  // throws if the decoder let bad intrinsics through (libFuzzer reports it)
  return 0;
}
