// The ingest plane's frame decoder (host/protocol/frame_message.h, docs/protocol.md): valid frames
// round-trip field for field, every rejection reason is reachable and names its field, no prefix or
// single-byte corruption of a valid message crashes or decodes to something else, and the depth
// decoding agrees bit for bit with the dataset path (depth_from_u16).
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "forcefield/camera.h"
#include "protocol/frame_message.h"

namespace forcefield::protocol {
namespace {

constexpr double kPoseTolerance = 1e-12;  // rotation matrix entries, unitless

FrameHeader sample_header(DepthEncoding e, uint32_t w, uint32_t h) {
  FrameHeader f;
  f.camera_id = 3;
  f.encoding = e;
  f.frame_seq = 41;
  f.stamp_ns = 1'700'000'000'123'456'789;
  f.width_px = w;
  f.height_px = h;
  f.depth_scale = e == DepthEncoding::k16UC1 ? 1000.0 : 0.0;
  f.fx_px = 385.5;
  f.fy_px = 386.25;
  f.cx_px = (w - 1) / 2.0;
  f.cy_px = (h - 1) / 2.0;
  f.min_depth_m = 0.1;
  f.max_depth_m = 4.0;
  f.t_W_C_m = Eigen::Vector3d(0.25, -0.5, 1.0);
  const double s = std::sqrt(0.5);
  f.q_W_C_xyzw = Eigen::Vector4d(0, s, 0, s);  // 90° about y
  return f;
}

std::vector<std::byte> message(const FrameHeader& h, std::span<const std::byte> pixels) {
  std::vector<std::byte> m(kFrameHeaderBytes + pixels.size());
  encode_frame_header(h, std::span<std::byte, kFrameHeaderBytes>(m.data(), kFrameHeaderBytes));
  std::memcpy(m.data() + kFrameHeaderBytes, pixels.data(), pixels.size());
  return m;
}

std::vector<std::byte> message_16(const FrameHeader& h, const std::vector<uint16_t>& raw) {
  return message(h, std::as_bytes(std::span(raw)));
}

TEST(FrameMessage, ValidFramesRoundTripFieldForField) {
  const FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
  const std::vector<uint16_t> raw{0, 500, 1000, 1500, 2000, 2500, 0, 65535, 1, 2, 3, 4};
  const auto m = message_16(h, raw);
  ASSERT_EQ(m.size(), kFrameHeaderBytes + 24);
  const DecodeFrameResult r = decode_frame(m);
  ASSERT_TRUE(r.ok()) << r.detail;
  const FrameHeader& d = r.frame.header;
  EXPECT_EQ(d.camera_id, h.camera_id);
  EXPECT_EQ(d.encoding, h.encoding);
  EXPECT_EQ(d.frame_seq, h.frame_seq);
  EXPECT_EQ(d.stamp_ns, h.stamp_ns);
  EXPECT_EQ(d.width_px, h.width_px);
  EXPECT_EQ(d.height_px, h.height_px);
  EXPECT_EQ(d.depth_scale, h.depth_scale);
  EXPECT_EQ(d.fx_px, h.fx_px);
  EXPECT_EQ(d.fy_px, h.fy_px);
  EXPECT_EQ(d.cx_px, h.cx_px);
  EXPECT_EQ(d.cy_px, h.cy_px);
  EXPECT_EQ(d.min_depth_m, h.min_depth_m);
  EXPECT_EQ(d.max_depth_m, h.max_depth_m);
  EXPECT_EQ(d.t_W_C_m, h.t_W_C_m);
  EXPECT_EQ(d.q_W_C_xyzw, h.q_W_C_xyzw);
  EXPECT_EQ(r.frame.pixels.size(), 24u);

  const Eigen::Matrix4d T = pose_of(d);
  Eigen::Matrix3d R_expected;
  R_expected << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  EXPECT_LT((T.topLeftCorner<3, 3>() - R_expected).cwiseAbs().maxCoeff(), kPoseTolerance);
  EXPECT_EQ(Eigen::Vector3d(T.topRightCorner<3, 1>()), h.t_W_C_m);
  const Intrinsics K = intrinsics_of(d);
  EXPECT_EQ(K.width, 4);
  EXPECT_EQ(K.fx, 385.5);
}

TEST(FrameMessage, Depth16IsScaledExactlyAsTheDatasetPath) {
  const FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
  const std::vector<uint16_t> raw{0, 500, 1000, 1500, 2000, 2500, 0, 65535, 1, 2, 3, 4};
  const auto m = message_16(h, raw);
  const DecodeFrameResult r = decode_frame(m);
  ASSERT_TRUE(r.ok()) << r.detail;
  DepthImage depth;
  decode_depth_m(r.frame, depth);
  const DepthImage expected = depth_from_u16(raw, 4, 3, 1000.0);
  ASSERT_EQ(depth.width, 4);
  ASSERT_EQ(depth.height, 3);
  ASSERT_EQ(depth.depth_m.size(), expected.depth_m.size());
  for (size_t i = 0; i < raw.size(); ++i) EXPECT_EQ(depth.depth_m[i], expected.depth_m[i]) << "pixel " << i;
  EXPECT_EQ(depth.depth_m[0], 0.0f);  // raw 0 is invalid
}

TEST(FrameMessage, Depth32KeepsMetresAndPlusInfAndMarksNanMinusInfAndNegativeInvalid) {
  const FrameHeader h = sample_header(DepthEncoding::k32FC1, 3, 2);
  const std::vector<float> d{0.75f, std::numeric_limits<float>::quiet_NaN(), 0.0f,
                             -1.0f, std::numeric_limits<float>::infinity(),  2.5f};
  const auto m = message(h, std::as_bytes(std::span(d)));
  const DecodeFrameResult r = decode_frame(m);
  ASSERT_TRUE(r.ok()) << r.detail;
  DepthImage depth;
  decode_depth_m(r.frame, depth);
  // +inf (REP 117: nothing within range) stays +inf, the free-space evidence of forgetting; the
  // integrator never fuses it (depth_pyramid.h).
  const std::vector<float> expected{0.75f, 0.0f, 0.0f, 0.0f, std::numeric_limits<float>::infinity(), 2.5f};
  EXPECT_EQ(depth.depth_m, expected);
  const std::vector<float> minus_inf{-std::numeric_limits<float>::infinity(), 1.0f, 1.0f, 1.0f, 1.0f, 1.0f};
  decode_depth_m(decode_frame(message(h, std::as_bytes(std::span(minus_inf)))).frame, depth);
  EXPECT_EQ(depth.depth_m[0], 0.0f);
}

// One mutation per reason: each is rejected with that reason and a detail naming the field.
TEST(FrameMessage, EveryRejectionReasonIsReachableAndNamed) {
  struct Case {
    const char* name;
    RejectReason reason;
    const char* detail_contains;
    std::function<void(FrameHeader&)> edit_header;
    std::function<void(std::vector<std::byte>&)> edit_bytes;
  };
  const auto poke = [](size_t offset, auto value) {
    return [offset, value](std::vector<std::byte>& m) { std::memcpy(m.data() + offset, &value, sizeof value); };
  };
  const std::vector<Case> cases{
      {"short", RejectReason::kTooShort, "shorter", nullptr, [](auto& m) { m.resize(100); }},
      {"magic", RejectReason::kBadMagic, "magic", nullptr, [](auto& m) { m[0] = std::byte{'X'}; }},
      {"version", RejectReason::kBadVersion, "version 3", nullptr, poke(4, uint16_t{3})},
      {"v1 joint count", RejectReason::kReservedNonZero, "reserved", nullptr, poke(40, uint32_t{7})},
      {"v2 without joints", RejectReason::kBadJoints, "joint_count 0", nullptr, poke(4, uint16_t{2})},
      {"v2 too many joints", RejectReason::kBadJoints, "joint_count 33", nullptr,
       [](auto& m) {
         const uint16_t v = 2;
         const uint32_t n = 33;
         std::memcpy(m.data() + 4, &v, 2);
         std::memcpy(m.data() + 40, &n, 4);
       }},
      {"header size", RejectReason::kBadHeaderSize, "header_bytes 128", nullptr, poke(6, uint16_t{128})},
      {"reserved", RejectReason::kReservedNonZero, "reserved", nullptr, poke(44, uint32_t{1})},
      {"encoding", RejectReason::kBadEncoding, "encoding 3", nullptr, poke(12, uint32_t{3})},
      {"zero width", RejectReason::kBadDimensions, "image 0x3", [](FrameHeader& h) { h.width_px = 0; }, nullptr},
      {"huge", RejectReason::kBadDimensions, "image 8193x3", [](FrameHeader& h) { h.width_px = 8193; }, nullptr},
      {"too many pixels", RejectReason::kBadDimensions, "8192x8192",
       [](FrameHeader& h) { h.width_px = h.height_px = 8192; }, nullptr},
      {"size", RejectReason::kSizeMismatch, "bytes", nullptr, [](auto& m) { m.push_back(std::byte{0}); }},
      {"fx", RejectReason::kBadIntrinsics, "fx", [](FrameHeader& h) { h.fx_px = 0; }, nullptr},
      {"fy nan", RejectReason::kBadIntrinsics, "fx",
       [](FrameHeader& h) { h.fy_px = std::numeric_limits<double>::quiet_NaN(); }, nullptr},
      {"cx far", RejectReason::kBadIntrinsics, "cx", [](FrameHeader& h) { h.cx_px = 100; }, nullptr},
      {"scale", RejectReason::kBadDepthScale, "depth_scale", [](FrameHeader& h) { h.depth_scale = -1; }, nullptr},
      {"range", RejectReason::kBadDepthRange, "depth range", [](FrameHeader& h) { h.max_depth_m = 0.05; }, nullptr},
      {"far", RejectReason::kBadPose, "translation", [](FrameHeader& h) { h.t_W_C_m.x() = 2000; }, nullptr},
      {"quaternion", RejectReason::kBadPose, "quaternion",
       [](FrameHeader& h) { h.q_W_C_xyzw = Eigen::Vector4d(0, 0, 0, 1.01); }, nullptr},
  };
  for (const Case& c : cases) {
    FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
    if (c.edit_header) c.edit_header(h);
    std::vector<std::byte> m = message_16(sample_header(DepthEncoding::k16UC1, 4, 3), std::vector<uint16_t>(12, 7));
    encode_frame_header(h, std::span<std::byte, kFrameHeaderBytes>(m.data(), kFrameHeaderBytes));
    if (c.edit_bytes) c.edit_bytes(m);
    const DecodeFrameResult r = decode_frame(m);
    EXPECT_EQ(r.reason, c.reason) << c.name << ": " << r.detail;
    EXPECT_NE(r.detail.find(c.detail_contains), std::string::npos) << c.name << ": " << r.detail;
    EXPECT_STRNE(to_string(r.reason), "unknown") << c.name;
  }
  // Found by fuzz_frame_message: a 16UC1 scale of 1e-300 made raw / scale overflow to inf.
  FrameHeader tiny = sample_header(DepthEncoding::k16UC1, 4, 3);
  tiny.depth_scale = 1e-300;
  EXPECT_EQ(decode_frame(message_16(tiny, std::vector<uint16_t>(12, 65535))).reason, RejectReason::kBadDepthScale);
  // A 32FC1 frame must carry depth_scale 0 (its pixels are metres already).
  FrameHeader h = sample_header(DepthEncoding::k32FC1, 2, 1);
  h.depth_scale = 1000;
  const std::vector<float> d{1.0f, 2.0f};
  EXPECT_EQ(decode_frame(message(h, std::as_bytes(std::span(d)))).reason, RejectReason::kBadDepthScale);
}

std::vector<std::byte> message_with_joints(FrameHeader h, const std::vector<double>& q,
                                           const std::vector<uint16_t>& raw) {
  h.joint_count = static_cast<uint32_t>(q.size());
  std::vector<std::byte> m(frame_message_bytes(h));
  encode_frame_header(h, std::span<std::byte, kFrameHeaderBytes>(m.data(), kFrameHeaderBytes));
  encode_joints(q, std::span(m).subspan(kFrameHeaderBytes, 8 * q.size()));
  std::memcpy(m.data() + kFrameHeaderBytes + 8 * q.size(), raw.data(), 2 * raw.size());
  return m;
}

// Version 2: the joint state between header and pixels, decoded exactly; the pixels after it.
TEST(FrameMessage, JointsRoundTripInVersion2AndFramesWithoutAreVersion1) {
  const FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
  const std::vector<uint16_t> raw{0, 500, 1000, 1500, 2000, 2500, 0, 65535, 1, 2, 3, 4};
  const std::vector<double> q{0.0, -0.785398163397448, 0.0, -2.356194490192345, 0.0, 1.5707963267949, 0.785};
  const auto m = message_with_joints(h, q, raw);
  ASSERT_EQ(m.size(), kFrameHeaderBytes + 8 * 7 + 24);
  uint16_t version = 0;
  std::memcpy(&version, m.data() + 4, 2);
  EXPECT_EQ(version, kFrameVersionWithJoints);
  const DecodeFrameResult r = decode_frame(m);
  ASSERT_TRUE(r.ok()) << r.detail;
  EXPECT_EQ(r.frame.header.joint_count, 7u);
  std::vector<double> got;
  decode_joints(r.frame, got);
  EXPECT_EQ(got, q);
  DepthImage depth;
  decode_depth_m(r.frame, depth);
  EXPECT_EQ(depth.depth_m, depth_from_u16(raw, 4, 3, 1000.0).depth_m);
  // Without joints the same frame is version 1, byte for byte the message of a version-1 sender.
  const auto v1 = message_16(h, raw);
  std::memcpy(&version, v1.data() + 4, 2);
  EXPECT_EQ(version, kFrameVersion);
  const DecodeFrameResult r1 = decode_frame(v1);
  ASSERT_TRUE(r1.ok()) << r1.detail;
  EXPECT_EQ(r1.frame.header.joint_count, 0u);
  decode_joints(r1.frame, got);
  EXPECT_TRUE(got.empty());
  // The size counts the joints: the version-1 length with a version-2 header is refused.
  auto short_by_joints = m;
  short_by_joints.resize(m.size() - 8);
  EXPECT_EQ(decode_frame(short_by_joints).reason, RejectReason::kSizeMismatch);
}

TEST(FrameMessage, NonFiniteOrHugeJointsAreRefusedNamingTheJoint) {
  const FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
  const std::vector<uint16_t> raw(12, 900);
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(), 1001.0}) {
    std::vector<double> q(7, 0.1);
    q[4] = bad;
    const DecodeFrameResult r = decode_frame(message_with_joints(h, q, raw));
    EXPECT_EQ(r.reason, RejectReason::kBadJoints) << bad;
    EXPECT_NE(r.detail.find("joint 4"), std::string::npos) << r.detail;
  }
  std::vector<double> q(kMaxFrameJoints, -999.0);
  EXPECT_TRUE(decode_frame(message_with_joints(h, q, raw)).ok());
}

// Every prefix of a valid message is rejected (never read past the end, never a partial frame).
TEST(FrameMessage, EveryTruncationIsRejected) {
  const std::vector<uint16_t> raw(12, 1234);
  const FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
  for (const auto& m : {message_16(h, raw), message_with_joints(h, std::vector<double>(7, 0.5), raw)}) {
    for (size_t n = 0; n < m.size(); ++n) {
      const DecodeFrameResult r = decode_frame(std::span(m.data(), n));
      EXPECT_FALSE(r.ok()) << "prefix of " << n << " bytes decoded";
      EXPECT_EQ(r.reason, n < kFrameHeaderBytes ? RejectReason::kTooShort : RejectReason::kSizeMismatch) << n;
    }
  }
}

// A property over single-byte corruptions of the header (fixed seed): each either is rejected or
// decodes to exactly the fields its bytes now say — the decoder never "repairs" a value (the
// camera id, sequence and timestamp are free-form; every other field is range-checked).
TEST(FrameMessage, SingleByteCorruptionsAreRejectedOrDecodedAsWritten) {
  std::mt19937 rng(20261217);
  const FrameHeader h = sample_header(DepthEncoding::k16UC1, 4, 3);
  const auto valid = message_16(h, std::vector<uint16_t>(12, 900));
  int rejected = 0, accepted = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    auto m = valid;
    const size_t at = rng() % kFrameHeaderBytes;
    m[at] = std::byte(static_cast<uint8_t>(rng()));
    const DecodeFrameResult r = decode_frame(m);
    if (!r.ok()) {
      ++rejected;
      continue;
    }
    ++accepted;
    // Re-encoding what was decoded gives back the corrupted bytes: nothing was changed silently.
    std::vector<std::byte> again(kFrameHeaderBytes);
    encode_frame_header(r.frame.header, std::span<std::byte, kFrameHeaderBytes>(again.data(), kFrameHeaderBytes));
    ASSERT_EQ(std::memcmp(again.data(), m.data(), kFrameHeaderBytes), 0) << "byte " << at;
  }
  EXPECT_GT(rejected, 0);
  EXPECT_GT(accepted, 0);
}

}  // namespace
}  // namespace forcefield::protocol
