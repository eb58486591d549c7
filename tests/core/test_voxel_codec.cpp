// The compact voxel encoding (voxel_codec.h): bit patterns, rounding, clamps and what "unobserved"
// encodes to. The shaders implement the same arithmetic (shaders/voxel_codec.glsl); the engine
// tests check that the device and this host code agree.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "forcefield/voxel_codec.h"

namespace forcefield {
namespace {

constexpr float kMu = 0.15f;                 // m
constexpr double kHalfUlp16 = 1.0 / 2048.0;  // relative rounding error of binary16
// m: half the snorm16 step at μ, plus float rounding of tsdf/μ and of the decode (a few ulps of μ)
constexpr double kTsdfHalfQuantumM = 0.15 / 32767.0 / 2.0 + 4 * 1.2e-7 * 0.15;

TEST(VoxelCodec, WeightBitPatternsAreBinary16) {
  EXPECT_EQ(codec::encode_weight16(0.0f), 0u);
  EXPECT_EQ(codec::encode_weight16(-1.0f), 0u);
  EXPECT_EQ(codec::encode_weight16(NAN), 0u);
  EXPECT_EQ(codec::encode_weight16(1.0f), 0x3C00u);
  EXPECT_EQ(codec::encode_weight16(0.5f), 0x3800u);
  EXPECT_EQ(codec::encode_weight16(2048.0f), 0x6800u);
  EXPECT_EQ(codec::encode_weight16(65504.0f), 0x7BFFu);
  EXPECT_EQ(codec::encode_weight16(1.0e9f), 0x7BFFu) << "large weights saturate, never infinity";
  EXPECT_EQ(codec::encode_weight16(1.0e-9f), 0x0400u) << "an observation never rounds to unobserved";
  // Round to nearest, ties to even: 1 + 2^-11 lies halfway between 1 and 1 + 2^-10.
  EXPECT_EQ(codec::encode_weight16(1.0f + 0x1p-11f), 0x3C00u);
  EXPECT_EQ(codec::encode_weight16(1.0f + 3 * 0x1p-11f), 0x3C02u);
  EXPECT_EQ(codec::encode_weight16(1.0f + 0x1p-11f + 0x1p-20f), 0x3C01u);
  // A carry out of the mantissa moves into the exponent: just below 2 rounds to 2.
  EXPECT_EQ(codec::encode_weight16(1.99995f), 0x4000u);
  // 2048 + 1 is a tie and stays 2048: the weight stops growing there (docs/merging.md).
  EXPECT_EQ(codec::encode_weight16(2049.0f), 0x6800u);
}

TEST(VoxelCodec, WeightRoundTripIsWithinHalfAnUlp) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> log_w(std::log(1e-4), std::log(6e4));
  for (int n = 0; n < 100000; ++n) {
    const auto w = static_cast<float>(std::exp(log_w(rng)));
    const float back = codec::decode_weight16(codec::encode_weight16(w));
    ASSERT_LE(std::abs(double(back) - double(w)), kHalfUlp16 * double(w) * (1 + 1e-6)) << w;
  }
}

TEST(VoxelCodec, TsdfIsSnorm16OfTsdfOverMu) {
  EXPECT_EQ(codec::encode_tsdf16(kMu, kMu), 32767u);
  EXPECT_EQ(codec::encode_tsdf16(-kMu, kMu), static_cast<uint32_t>(-32767) & 0xFFFFu);
  EXPECT_EQ(codec::encode_tsdf16(2 * kMu, kMu), 32767u) << "clamped to ±μ";
  EXPECT_EQ(codec::encode_tsdf16(0.0f, kMu), 0u);
  EXPECT_FLOAT_EQ(codec::decode_tsdf16(32767u, kMu), kMu);
  EXPECT_FLOAT_EQ(codec::decode_tsdf16(static_cast<uint32_t>(-32767) & 0xFFFFu, kMu), -kMu);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> t(-kMu, kMu);
  for (int n = 0; n < 100000; ++n) {
    const float v = t(rng);
    const float back = codec::decode_tsdf16(codec::encode_tsdf16(v, kMu), kMu);
    ASSERT_LE(std::abs(double(back) - double(v)), kTsdfHalfQuantumM) << v;
  }
}

TEST(VoxelCodec, UnobservedIsAllZeroBitsAndDecodesLikeEveryReadback) {
  EXPECT_EQ(codec::encode_voxel16(0.07f, 0.0f, kMu), 0u);
  float t = -1, w = -1;
  codec::decode_voxel16(0u, kMu, t, w);
  EXPECT_EQ(w, 0.0f);
  EXPECT_EQ(t, kMu);
  codec::decode_voxel16(codec::encode_voxel16(-0.05f, 3.0f, kMu), kMu, t, w);
  EXPECT_EQ(w, 3.0f);
  EXPECT_NEAR(t, -0.05f, kTsdfHalfQuantumM);
}

}  // namespace
}  // namespace forcefield
