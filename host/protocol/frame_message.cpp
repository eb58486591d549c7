#include "protocol/frame_message.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include <Eigen/Geometry>

namespace forcefield::protocol {

// The wire is little-endian and so are the machines we build for; a big-endian port would
// byte-swap in get/put below.
static_assert(std::endian::native == std::endian::little, "the frame codec assumes a little-endian host");

namespace {

// Byte offsets of the header (docs/protocol.md, "Depth frame, versions 1 and 2"); the two versions
// differ only in kJointCount (reserved, 0, in version 1).
enum Offset : size_t {
  kMagic = 0,
  kVersion = 4,
  kHeaderBytes = 6,
  kCameraId = 8,
  kEncoding = 12,
  kFrameSeq = 16,
  kStampNs = 24,
  kWidth = 32,
  kHeight = 36,
  kJointCount = 40,
  kReserved = 44,
  kDepthScale = 48,
  kFx = 56,
  kFy = 64,
  kCx = 72,
  kCy = 80,
  kMinDepth = 88,
  kMaxDepth = 96,
  kTranslation = 104,  // 3 × f64
  kQuaternion = 128,   // 4 × f64, x y z w
  kEnd = 160,
};
static_assert(kEnd == kFrameHeaderBytes);

template <typename T>
T get(std::span<const std::byte> m, size_t offset) {
  T v;
  std::memcpy(&v, m.data() + offset, sizeof v);
  return v;
}
template <typename T>
void put(std::span<std::byte, kFrameHeaderBytes> m, size_t offset, T v) {
  std::memcpy(m.data() + offset, &v, sizeof v);
}

DecodeFrameResult reject(RejectReason reason, std::string detail) {
  DecodeFrameResult r;
  r.reason = reason;
  r.detail = std::move(detail);
  return r;
}

bool finite_in(double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; }

}  // namespace

const char* to_string(DepthEncoding encoding) {
  switch (encoding) {
    case DepthEncoding::k16UC1: return "16UC1";
    case DepthEncoding::k32FC1: return "32FC1";
  }
  return "unknown";
}

const char* to_string(RejectReason reason) {
  switch (reason) {
    case RejectReason::kNone: return "none";
    case RejectReason::kTooShort: return "too_short";
    case RejectReason::kBadMagic: return "bad_magic";
    case RejectReason::kBadVersion: return "bad_version";
    case RejectReason::kBadHeaderSize: return "bad_header_size";
    case RejectReason::kReservedNonZero: return "reserved_nonzero";
    case RejectReason::kBadEncoding: return "bad_encoding";
    case RejectReason::kBadDimensions: return "bad_dimensions";
    case RejectReason::kSizeMismatch: return "size_mismatch";
    case RejectReason::kBadIntrinsics: return "bad_intrinsics";
    case RejectReason::kBadDepthScale: return "bad_depth_scale";
    case RejectReason::kBadDepthRange: return "bad_depth_range";
    case RejectReason::kBadPose: return "bad_pose";
    case RejectReason::kBadJoints: return "bad_joints";
    case RejectReason::kCount: break;
  }
  return "unknown";
}

DecodeFrameResult decode_frame(std::span<const std::byte> m) {
  if (m.size() < kFrameHeaderBytes) {
    return reject(RejectReason::kTooShort, "message of " + std::to_string(m.size()) + " bytes is shorter than the " +
                                               std::to_string(kFrameHeaderBytes) + "-byte header");
  }
  if (std::memcmp(m.data(), kFrameMagic.data(), kFrameMagic.size()) != 0) {
    return reject(RejectReason::kBadMagic, "magic is not 'FFDF'");
  }
  const auto version = get<uint16_t>(m, kVersion);
  if (version != kFrameVersion && version != kFrameVersionWithJoints) {
    return reject(RejectReason::kBadVersion, "version " + std::to_string(version) + " (this build speaks " +
                                                 std::to_string(kFrameVersion) + " and " +
                                                 std::to_string(kFrameVersionWithJoints) + ")");
  }
  const auto header_bytes = get<uint16_t>(m, kHeaderBytes);
  if (header_bytes != kFrameHeaderBytes) {
    return reject(RejectReason::kBadHeaderSize, "header_bytes " + std::to_string(header_bytes) +
                                                    " (versions 1, 2: " + std::to_string(kFrameHeaderBytes) + ")");
  }
  const auto joint_count = get<uint32_t>(m, kJointCount);
  if (get<uint32_t>(m, kReserved) != 0 || (version == kFrameVersion && joint_count != 0)) {
    return reject(RejectReason::kReservedNonZero, version == kFrameVersion
                                                      ? "reserved header words must be 0 (version 1 has no joint_count)"
                                                      : "the reserved header word at offset 44 must be 0");
  }
  // One encoding per frame: version 2 always carries joints (a frame without is version 1).
  if (version == kFrameVersionWithJoints && (joint_count == 0 || joint_count > kMaxFrameJoints)) {
    return reject(RejectReason::kBadJoints, "joint_count " + std::to_string(joint_count) + " (version 2: 1 ... " +
                                                std::to_string(kMaxFrameJoints) +
                                                "; a frame without joints is version 1)");
  }
  FrameHeader h;
  h.joint_count = joint_count;
  h.camera_id = get<uint32_t>(m, kCameraId);
  const auto encoding = get<uint32_t>(m, kEncoding);
  if (encoding != uint32_t(DepthEncoding::k16UC1) && encoding != uint32_t(DepthEncoding::k32FC1)) {
    return reject(RejectReason::kBadEncoding, "encoding " + std::to_string(encoding) + " (1 = 16UC1, 2 = 32FC1)");
  }
  h.encoding = static_cast<DepthEncoding>(encoding);
  h.frame_seq = get<uint64_t>(m, kFrameSeq);
  h.stamp_ns = get<int64_t>(m, kStampNs);
  h.width_px = get<uint32_t>(m, kWidth);
  h.height_px = get<uint32_t>(m, kHeight);
  const uint64_t pixels = uint64_t{h.width_px} * h.height_px;  // both < 2^32: no overflow
  if (h.width_px == 0 || h.height_px == 0 || h.width_px > kMaxFrameSidePx || h.height_px > kMaxFrameSidePx ||
      pixels > kMaxFramePixels) {
    return reject(RejectReason::kBadDimensions,
                  "image " + std::to_string(h.width_px) + "x" + std::to_string(h.height_px) + " (each side 1.." +
                      std::to_string(kMaxFrameSidePx) + ", at most " + std::to_string(kMaxFramePixels) + " pixels)");
  }
  const uint64_t expected = frame_message_bytes(h);
  if (m.size() != expected) {
    return reject(RejectReason::kSizeMismatch,
                  "message of " + std::to_string(m.size()) + " bytes; a " + std::to_string(h.width_px) + "x" +
                      std::to_string(h.height_px) + " " + to_string(h.encoding) + " frame with " +
                      std::to_string(h.joint_count) + " joints is " + std::to_string(expected));
  }
  h.depth_scale = get<double>(m, kDepthScale);
  if (h.encoding == DepthEncoding::k16UC1 ? !finite_in(h.depth_scale, kMinDepthScale, kMaxDepthScale)
                                          : h.depth_scale != 0.0) {
    return reject(RejectReason::kBadDepthScale,
                  "depth_scale " + std::to_string(h.depth_scale) +
                      (h.encoding == DepthEncoding::k16UC1 ? " (16UC1: raw units per metre, in [1, 1e6])"
                                                           : " (32FC1 frames carry metres: depth_scale must be 0)"));
  }
  h.fx_px = get<double>(m, kFx);
  h.fy_px = get<double>(m, kFy);
  h.cx_px = get<double>(m, kCx);
  h.cy_px = get<double>(m, kCy);
  const double w = h.width_px, hh = h.height_px;
  if (!finite_in(h.fx_px, std::numeric_limits<double>::min(), kMaxFocalLengthPx) ||
      !finite_in(h.fy_px, std::numeric_limits<double>::min(), kMaxFocalLengthPx) || !finite_in(h.cx_px, -w, 2 * w) ||
      !finite_in(h.cy_px, -hh, 2 * hh)) {
    return reject(RejectReason::kBadIntrinsics, "fx, fy in (0, 1e6] px and cx in [-w, 2w], cy in [-h, 2h] px; got " +
                                                    std::to_string(h.fx_px) + ", " + std::to_string(h.fy_px) + ", " +
                                                    std::to_string(h.cx_px) + ", " + std::to_string(h.cy_px));
  }
  h.min_depth_m = get<double>(m, kMinDepth);
  h.max_depth_m = get<double>(m, kMaxDepth);
  if (!finite_in(h.min_depth_m, 0.0, kMaxDepthRangeM) || !finite_in(h.max_depth_m, 0.0, kMaxDepthRangeM) ||
      !(h.max_depth_m > h.min_depth_m)) {
    return reject(RejectReason::kBadDepthRange, "depth range [" + std::to_string(h.min_depth_m) + ", " +
                                                    std::to_string(h.max_depth_m) + "] m: need 0 <= min < max <= 1000");
  }
  for (int a = 0; a < 3; ++a) h.t_W_C_m[a] = get<double>(m, kTranslation + 8 * size_t(a));
  for (int a = 0; a < 4; ++a) h.q_W_C_xyzw[a] = get<double>(m, kQuaternion + 8 * size_t(a));
  if (!h.t_W_C_m.allFinite() || h.t_W_C_m.norm() > kMaxTranslationM) {
    return reject(RejectReason::kBadPose, "translation not finite or farther than 1000 m");
  }
  if (!h.q_W_C_xyzw.allFinite() || std::abs(h.q_W_C_xyzw.norm() - 1.0) > kQuaternionNormTolerance) {
    return reject(RejectReason::kBadPose, "quaternion not finite or not of unit norm (tolerance 1e-3)");
  }
  const size_t joint_bytes = 8 * size_t{h.joint_count};
  for (uint32_t j = 0; j < h.joint_count; ++j) {
    const double q = get<double>(m, kFrameHeaderBytes + 8 * size_t{j});
    if (!finite_in(q, -kMaxJointAbs, kMaxJointAbs)) {
      return reject(RejectReason::kBadJoints,
                    "joint " + std::to_string(j) + " is " + std::to_string(q) + " (finite, |q| <= 1000 rad or m)");
    }
  }
  DecodeFrameResult r;
  r.frame.header = h;
  r.frame.joints = m.subspan(kFrameHeaderBytes, joint_bytes);
  r.frame.pixels = m.subspan(kFrameHeaderBytes + joint_bytes);
  return r;
}

void encode_frame_header(const FrameHeader& h, std::span<std::byte, kFrameHeaderBytes> out) {
  std::memset(out.data(), 0, out.size());
  std::memcpy(out.data() + kMagic, kFrameMagic.data(), kFrameMagic.size());
  put<uint16_t>(out, kVersion, h.joint_count == 0 ? kFrameVersion : kFrameVersionWithJoints);
  put<uint16_t>(out, kHeaderBytes, static_cast<uint16_t>(kFrameHeaderBytes));
  put<uint32_t>(out, kCameraId, h.camera_id);
  put<uint32_t>(out, kEncoding, static_cast<uint32_t>(h.encoding));
  put<uint64_t>(out, kFrameSeq, h.frame_seq);
  put<int64_t>(out, kStampNs, h.stamp_ns);
  put<uint32_t>(out, kWidth, h.width_px);
  put<uint32_t>(out, kHeight, h.height_px);
  put<uint32_t>(out, kJointCount, h.joint_count);
  put<double>(out, kDepthScale, h.depth_scale);
  put<double>(out, kFx, h.fx_px);
  put<double>(out, kFy, h.fy_px);
  put<double>(out, kCx, h.cx_px);
  put<double>(out, kCy, h.cy_px);
  put<double>(out, kMinDepth, h.min_depth_m);
  put<double>(out, kMaxDepth, h.max_depth_m);
  for (int a = 0; a < 3; ++a) put<double>(out, kTranslation + 8 * size_t(a), h.t_W_C_m[a]);
  for (int a = 0; a < 4; ++a) put<double>(out, kQuaternion + 8 * size_t(a), h.q_W_C_xyzw[a]);
}

void encode_joints(std::span<const double> q, std::span<std::byte> out) {
  for (size_t j = 0; j < q.size() && 8 * j + 8 <= out.size(); ++j) std::memcpy(out.data() + 8 * j, &q[j], 8);
}

void decode_joints(const FrameView& frame, std::vector<double>& out) {
  out.resize(frame.header.joint_count);
  for (size_t j = 0; j < out.size(); ++j) std::memcpy(&out[j], frame.joints.data() + 8 * j, 8);
}

Intrinsics intrinsics_of(const FrameHeader& h) {
  return pinhole(h.fx_px, h.fy_px, h.cx_px, h.cy_px, static_cast<int>(h.width_px), static_cast<int>(h.height_px));
}

Eigen::Matrix4d pose_of(const FrameHeader& h) {
  const Eigen::Quaterniond q(h.q_W_C_xyzw[3], h.q_W_C_xyzw[0], h.q_W_C_xyzw[1], h.q_W_C_xyzw[2]);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix();
  T.topRightCorner<3, 1>() = h.t_W_C_m;
  return T;
}

void decode_depth_m(const FrameView& frame, DepthImage& out) {
  const FrameHeader& h = frame.header;
  const size_t n = size_t{h.width_px} * h.height_px;
  out.width = static_cast<int>(h.width_px);
  out.height = static_cast<int>(h.height_px);
  out.depth_m.resize(n);
  const std::byte* p = frame.pixels.data();
  if (h.encoding == DepthEncoding::k16UC1) {
    const double inv_scale = 1.0 / h.depth_scale;  // as depth_from_u16 (the PNG path of `fuse`)
    for (size_t i = 0; i < n; ++i) {
      uint16_t raw;
      std::memcpy(&raw, p + 2 * i, 2);
      out.depth_m[i] = static_cast<float>(raw * inv_scale);  // raw 0 → 0, invalid
    }
  } else {
    for (size_t i = 0; i < n; ++i) {
      float d;
      std::memcpy(&d, p + 4 * i, 4);
      // NaN, −inf, ≤ 0 → 0 (invalid, no evidence). +inf stays: REP 117's "nothing within range",
      // which the integrator never fuses but forgetting reads as free space up to max_depth_m.
      out.depth_m[i] = (std::isfinite(d) && d > 0.0f) || d == INFINITY ? d : 0.0f;
    }
  }
}

}  // namespace forcefield::protocol
