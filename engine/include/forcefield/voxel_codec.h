#pragma once
// The compact voxel encoding (VoxelStorage::kCompact16), shared bit for bit by the host (this
// header) and the shaders (shaders/voxel_codec.glsl):
//
//   bits  0–15: tsdf as a signed normalised int16, q = roundEven(clamp(tsdf_m / μ, −1, 1)·32767);
//               decoded as q · (μ / 32767). Resolution μ/32767 (4.6 µm at μ = 0.15 m).
//   bits 16–31: weight as an IEEE binary16, rounded to nearest even from the float32 weight.
//               An observed voxel's weight is clamped to [2^-14, 65504] (the normal binary16
//               range), so an observation never rounds to "unobserved" and nothing overflows.
//               Raw 0 (weight 0) is an unobserved voxel, as in the float32 layout.
//
// Every step is integer arithmetic or an exactly rounded float operation, so the GPU and the
// CPU reference produce the same bits from the same float32 inputs. docs/merging.md explains
// what the 11-bit weight costs (a weight stops growing once an observation adds less than half
// an ulp: at 2048 for weight-1 observations) and measures the accuracy against float32.
// Thread safety: pure functions; any thread.
#include <bit>
#include <cmath>
#include <cstdint>

namespace forcefield::codec {

inline constexpr float kSnorm16Max = 32767.0f;
inline constexpr float kMinObservedWeight = 6.103515625e-05f;  // 2^-14, smallest normal binary16
inline constexpr float kMaxWeight16 = 65504.0f;                // largest finite binary16

/// float32 weight (≥ 0) → binary16 bits, round to nearest even; 0 stays 0.
inline uint32_t encode_weight16(float weight) {
  if (!(weight > 0.0f)) return 0u;
  const float w = std::fmin(std::fmax(weight, kMinObservedWeight), kMaxWeight16);
  const uint32_t b = std::bit_cast<uint32_t>(w);
  // RNE on the 13 dropped mantissa bits; a carry runs into the exponent as it should.
  const uint32_t rounded = b + 0x0FFFu + ((b >> 13) & 1u);
  return (rounded >> 13) - (112u << 10);  // rebias the exponent: 127 − 15 = 112
}

/// binary16 bits (normal or 0) → float32, exact.
inline float decode_weight16(uint32_t h) {
  h &= 0xFFFFu;
  if (h == 0u) return 0.0f;
  return std::bit_cast<float>((h + (112u << 10)) << 13);
}

/// tsdf (m) → int16 bits (two's complement in the low 16 bits).
inline uint32_t encode_tsdf16(float tsdf_m, float mu_m) {
  const float c = std::fmin(std::fmax(tsdf_m / mu_m, -1.0f), 1.0f);
  const int32_t q = static_cast<int32_t>(std::nearbyint(c * kSnorm16Max));  // default mode: RNE
  return static_cast<uint32_t>(q) & 0xFFFFu;
}

inline float decode_tsdf16(uint32_t bits, float mu_m) {
  const auto q = static_cast<int16_t>(static_cast<uint16_t>(bits & 0xFFFFu));
  return static_cast<float>(q) * (mu_m / kSnorm16Max);
}

inline uint32_t encode_voxel16(float tsdf_m, float weight, float mu_m) {
  const uint32_t w = encode_weight16(weight);
  return w == 0u ? 0u : (encode_tsdf16(tsdf_m, mu_m) | (w << 16));
}

/// Decodes into (tsdf_m, weight); an unobserved voxel gives (μ, 0) like every readback.
inline void decode_voxel16(uint32_t raw, float mu_m, float& tsdf_m, float& weight) {
  weight = decode_weight16(raw >> 16);
  tsdf_m = weight > 0.0f ? decode_tsdf16(raw, mu_m) : mu_m;
}

}  // namespace forcefield::codec
