#pragma once
// The ingest plane's wire format: one depth frame per message, a fixed little-endian header
// followed by the raw image, as specified in docs/protocol.md ("Depth frame, versions 1 and 2"). The
// header carries what a ROS sensor_msgs/Image + CameraInfo pair carries that the fusion needs:
// camera id, sensor timestamp, size, the pinhole K (fx, fy, cx, cy), the encoding of REP-118
// (16UC1 with a depth scale and 0 = invalid, or 32FC1 metres with NaN/0 = invalid), the depth
// range, and the pose T_W_C. Version 2 adds the robot's joint state at the frame's time (joint_count
// f64 positions between the header and the pixels), which the service's self-filter needs; a
// version-1 frame is a version-2 frame without joints, and the encoder writes version 1 whenever
// there are none, so a sender without joints speaks to every service.
//
// decode_frame() checks size, magic, version, header size, reserved fields and the range of every
// field *before* anything is allocated or any pixel is read; a rejection carries a reason (for the
// service's counters) and a sentence naming the field. A valid frame is decoded without
// allocating; a rejection allocates only its short detail string.
// Threading: free functions on caller-owned bytes; safe from any number of threads.
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"

namespace forcefield::protocol {

inline constexpr std::array<uint8_t, 4> kFrameMagic{'F', 'F', 'D', 'F'};  // "forcefield depth frame"
inline constexpr uint16_t kFrameVersion = 1;                              // without joints
inline constexpr uint16_t kFrameVersionWithJoints = 2;                    // joint_count f64 after the header
inline constexpr size_t kFrameHeaderBytes = 160;
// At most this many joint positions per frame (a 7-axis arm, a hand, a mobile base and a gripper
// together stay well below it).
inline constexpr uint32_t kMaxFrameJoints = 32;
// |q| above this (radians for a revolute joint, metres for a prismatic one) is refused: no joint
// turns a thousand radians from its zero, and the bound keeps forward kinematics finite.
inline constexpr double kMaxJointAbs = 1000.0;
// Bounds that keep one message, and so the service's memory, finite whatever a sender writes.
inline constexpr uint32_t kMaxFrameSidePx = 8192;
inline constexpr uint64_t kMaxFramePixels = uint64_t{4096} * 4096;  // 64 MiB of 32FC1
inline constexpr uint64_t kMaxFrameMessageBytes = kFrameHeaderBytes + 8 * kMaxFrameJoints + kMaxFramePixels * 4;
inline constexpr double kMaxFocalLengthPx = 1e6;
// 16UC1 depth scale, raw units per metre: 1000 for millimetres, 5000 for TUM. Below 1 (more than a
// metre per unit) no sensor writes, and far below it raw / scale overflows float (the fuzz target
// found a scale of 1e-300 giving infinite depths).
inline constexpr double kMinDepthScale = 1.0;
inline constexpr double kMaxDepthScale = 1e6;
inline constexpr double kMaxDepthRangeM = 1000.0;         // max_depth_m above this is refused
inline constexpr double kMaxTranslationM = 1000.0;        // |t_W_C| above this is refused
inline constexpr double kQuaternionNormTolerance = 1e-3;  // | ‖q‖ − 1 | above this is refused

enum class DepthEncoding : uint32_t {
  k16UC1 = 1,  // uint16 raw units, metres = raw / depth_scale, 0 = invalid
  k32FC1 = 2,  // float32 metres, NaN or 0 = invalid (negative, −inf too); +inf = nothing within range
};
const char* to_string(DepthEncoding encoding);
inline constexpr size_t bytes_per_pixel(DepthEncoding e) { return e == DepthEncoding::k16UC1 ? 2 : 4; }

/// Why a message was rejected; the service counts each (status: "rejected by reason").
enum class RejectReason : uint32_t {
  kNone = 0,
  kTooShort,         // fewer bytes than the header
  kBadMagic,         // not a forcefield depth frame
  kBadVersion,       // a version this build does not speak
  kBadHeaderSize,    // header_bytes differs from the version's
  kReservedNonZero,  // a reserved field is not 0
  kBadEncoding,      // encoding not 16UC1 / 32FC1
  kBadDimensions,    // width/height 0, above kMaxFrameSidePx, or more than kMaxFramePixels
  kSizeMismatch,     // message size ≠ header + width·height·bytes per pixel
  kBadIntrinsics,    // fx, fy, cx, cy out of range
  kBadDepthScale,    // 16UC1 depth scale out of range (or non-zero for 32FC1)
  kBadDepthRange,    // min/max depth out of range
  kBadPose,          // non-finite or too far translation, non-unit quaternion
  kBadJoints,        // version 2: more than kMaxFrameJoints, or a position non-finite or beyond kMaxJointAbs
  kCount,
};
const char* to_string(RejectReason reason);

/// The header's fields, decoded (or to encode). Units: pixels, metres, nanoseconds.
struct FrameHeader {
  uint32_t camera_id = 0;
  DepthEncoding encoding = DepthEncoding::k32FC1;
  uint64_t frame_seq = 0;  // the sender's sequence number (not interpreted)
  int64_t stamp_ns = 0;    // sensor timestamp, nanoseconds on the sender's clock
  uint32_t width_px = 0, height_px = 0;
  double depth_scale = 0;  // 16UC1: raw units per metre (> 0); 32FC1: 0
  double fx_px = 0, fy_px = 0, cx_px = 0, cy_px = 0;
  double min_depth_m = 0, max_depth_m = 0;
  Eigen::Vector3d t_W_C_m = Eigen::Vector3d::Zero();
  Eigen::Vector4d q_W_C_xyzw = Eigen::Vector4d(0, 0, 0, 1);  // rotation of the camera in W (unit)
  // Joint positions that follow the header (version 2); 0 = none, and the frame is version 1.
  uint32_t joint_count = 0;
};

/// Bytes of the message of a frame with this header: header, joints, pixels (no overflow: every
/// factor is bounded by the decoder before it is used, and u64 holds the largest product).
inline uint64_t frame_message_bytes(const FrameHeader& h) {
  return kFrameHeaderBytes + 8 * uint64_t{h.joint_count} +
         uint64_t{h.width_px} * h.height_px * bytes_per_pixel(h.encoding);
}

/// A decoded frame: the header, the joint positions and the pixel bytes (views into the message;
/// the joints are 8 · joint_count bytes of little-endian f64, read them with decode_joints).
struct FrameView {
  FrameHeader header;
  std::span<const std::byte> joints;
  std::span<const std::byte> pixels;
};

struct DecodeFrameResult {
  RejectReason reason = RejectReason::kNone;  // kNone: `frame` is valid
  std::string detail;                         // the field and value, for the log (empty when valid)
  FrameView frame;
  bool ok() const { return reason == RejectReason::kNone; }
};

/// Checks and decodes one message. Never throws on any input; `detail` may allocate a short string
/// on rejection only.
DecodeFrameResult decode_frame(std::span<const std::byte> message);

/// Writes the header for `h` into `out` (kFrameHeaderBytes): version 1 when h.joint_count is 0,
/// else version 2. The caller appends the joints (encode_joints), then the pixels.
/// Does not validate: decode_frame is the one check (clients may round-trip to test).
void encode_frame_header(const FrameHeader& h, std::span<std::byte, kFrameHeaderBytes> out);

/// Writes `q` as little-endian f64 into `out` (8 · q.size() bytes, which the caller provides).
void encode_joints(std::span<const double> q, std::span<std::byte> out);

/// The joint positions of a valid frame, into `out` (resized to joint_count; no allocation once it
/// has held that many).
void decode_joints(const FrameView& frame, std::vector<double>& out);

/// The pinhole intrinsics and the pose T_W_C (4×4, unit quaternion normalised) of a valid header.
Intrinsics intrinsics_of(const FrameHeader& h);
Eigen::Matrix4d pose_of(const FrameHeader& h);

/// The depth in metres of a valid frame (16UC1 scaled; invalid pixels as 0, +inf of 32FC1 kept as
/// +inf: free space to the range, depth_pyramid.h). Writes into `out`,
/// reusing its storage (no allocation once it has held a frame of this size).
void decode_depth_m(const FrameView& frame, DepthImage& out);

}  // namespace forcefield::protocol
