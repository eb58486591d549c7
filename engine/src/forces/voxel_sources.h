#pragma once
// Private: where the optimised evaluator's voxels come from. A Source hides the storage:
//   Source::Plane plane(i)                                  the x-plane i (bounds checked by the caller)
//   void read(const Plane&, v, tsdf_m, weight)              voxel v = j·nz + k of that plane
//   template <int N> void load4(plane, v, s, c0, t, w)      cells c0 … c0 + 3 of a row of N cells
//                                                           from voxel v on, s apart (clamped to
//                                                           the last cell), as tsdf and weight vectors
// Three sources: a VolumeData covering the volume (compute_forces_cpu) and the slabs of a volume
// in host-visible memory in either VoxelStorage (compute_forces_from_slabs, ForceQuery's host
// path). Plus the usable-voxel test every source's values go through.
//
// Torn-free slab reads. The slabs may be written by the device while they are read here (a frame
// integrating while a control loop queries). Each voxel is therefore read with ONE relaxed atomic
// load of its whole word — 8 bytes for a float32 (tsdf_m, weight) pair, 4 for a compact16 word —
// and split afterwards; never as two 4-byte loads, which could take the distance from one frame
// and the weight from the next. Why one load is enough: the voxels are naturally aligned (slabs
// start at mapped allocations, voxels are 8 or 4 bytes apart; compute_forces_from_slabs checks
// the slab pointers), aligned 8-byte and 4-byte accesses are single-copy atomic on x86-64 (Intel
// SDM vol. 3A, "Guaranteed Atomic Operations") and on AArch64 (Arm ARM, "Single-copy
// atomicity"), and
// integrate.comp writes each voxel as one element of that size (its FF_QUAD_INT64 build for
// float32: one 64-bit element of a u64vec4 or one uint64_t; compact16: one uint), so the writer
// never splits it either. A relaxed load compiles to a plain mov / ldr: the atomicity costs no
// instruction, only the compiler's freedom to merge or split these loads. It also makes the read
// well-defined for ThreadSanitizer. The plain integrate.comp build (no shaderInt64) stores vec2s,
// which is why ForceQuery refuses the host path for float32 volumes there.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <span>

#include "forcefield/voxel_codec.h"
#include "row_sums.h"

namespace forcefield::forces_detail {

static_assert(std::endian::native == std::endian::little,
              "a float32 voxel's tsdf is the low half of its 64-bit word on little-endian hosts only");

// One voxel word, loaded with a single relaxed atomic access (the address must be aligned to the
// word's size). may_alias: the memory holds floats (a VolumeData) or device-written words.
using AliasedU64 = uint64_t __attribute__((may_alias));
using v2u64 = uint64_t __attribute__((vector_size(16)));
using AliasedU32 = uint32_t __attribute__((may_alias));
inline uint64_t load_word64(const std::byte* p) {
  return __atomic_load_n(reinterpret_cast<const AliasedU64*>(p), __ATOMIC_RELAXED);
}
inline uint32_t load_word32(const std::byte* p) {
  return __atomic_load_n(reinterpret_cast<const AliasedU32*>(p), __ATOMIC_RELAXED);
}

// The generic four-cell load: one read() per cell.
template <int N, typename Source>
inline void load4_by_read(const Source& src, const typename Source::Plane& plane, int64_t v, int64_t s, int c0, v4f& t,
                          v4f& w) {
  for (int l = 0; l < 4; ++l) {
    float tsdf_m, weight;
    src.read(plane, v + std::min(c0 + l, N - 1) * s, tsdf_m, weight);
    t[l] = tsdf_m;
    w[l] = weight;
  }
}

// Reads voxels of a VolumeData that covers the whole volume.
struct VolumeDataSource {
  const float* tsdf_m;
  const float* weight;
  int64_t plane_voxels;
  struct Plane {
    const float* tsdf_m;
    const float* weight;
  };
  Plane plane(int64_t i) const { return {tsdf_m + i * plane_voxels, weight + i * plane_voxels}; }
  static void read(const Plane& p, int64_t v, float& tsdf, float& w) {
    tsdf = p.tsdf_m[v];
    w = p.weight[v];
  }
  template <int N>
  void load4(const Plane& plane, int64_t v, int64_t s, int c0, v4f& t, v4f& w) const {
    load4_by_read<N>(*this, plane, v, s, c0, t, w);
  }
};

// VoxelStorage::kFloat32: interleaved (tsdf_m, weight) floats, one 64-bit word per voxel (tsdf in
// the low half).
struct Float32Voxels {
  static constexpr int64_t kBytes = 2 * sizeof(float);
  static void load(const std::byte* p, float& tsdf, float& w) {
    const uint64_t word = load_word64(p);  // one access: tsdf and weight of the same frame
    tsdf = std::bit_cast<float>(static_cast<uint32_t>(word));
    w = std::bit_cast<float>(static_cast<uint32_t>(word >> 32));
  }
  // Interleaved pairs: one 8-byte atomic load per voxel, then split tsdf and weight lanes. The
  // words go into vector registers directly (a vector initialiser, not an array copied through
  // memory: two 8-byte stores read back as one 16-byte load defeat store forwarding and made the
  // host path 4× slower).
  template <int N>
  static void load4(const std::byte* base, int64_t v, int64_t s, int c0, v4f& t, v4f& w) {
    const v2u64 lo = {load_word64(base + (v + std::min(c0 + 0, N - 1) * s) * 8),
                      load_word64(base + (v + std::min(c0 + 1, N - 1) * s) * 8)};
    const v2u64 hi = {load_word64(base + (v + std::min(c0 + 2, N - 1) * s) * 8),
                      load_word64(base + (v + std::min(c0 + 3, N - 1) * s) * 8)};
    const v4f a = (v4f)lo, b = (v4f)hi;  // (tsdf, weight) pairs
    t = __builtin_shufflevector(a, b, 0, 2, 4, 6);
    w = __builtin_shufflevector(a, b, 1, 3, 5, 7);
  }
};

// VoxelStorage::kCompact16: one uint32 per voxel (forcefield/voxel_codec.h).
struct Compact16Voxels {
  static constexpr int64_t kBytes = sizeof(uint32_t);
  float mu_m;
  float scale;  // mu_m / 32767 in float, as decode_tsdf16 computes it
  explicit Compact16Voxels(float mu) : mu_m(mu), scale(mu / codec::kSnorm16Max) {}
  void load(const std::byte* p, float& tsdf, float& w) const {
    codec::decode_voxel16(load_word32(p), mu_m, tsdf, w);  // one access per voxel
  }
  // codec::decode_voxel16 on four words at once, the same integer and float steps; an
  // unobserved voxel's tsdf is not set to μ here (its weight 0 makes it unusable anyway).
  template <int N>
  void load4(const std::byte* base, int64_t v, int64_t s, int c0, v4f& t, v4f& w) const {
    const v4u raw = {load_word32(base + (v + std::min(c0 + 0, N - 1) * s) * 4),
                     load_word32(base + (v + std::min(c0 + 1, N - 1) * s) * 4),
                     load_word32(base + (v + std::min(c0 + 2, N - 1) * s) * 4),
                     load_word32(base + (v + std::min(c0 + 3, N - 1) * s) * 4)};
    const v4u h = raw >> 16;
    const v4u weight_bits = ((h + (112u << 10)) << 13) & (v4u)(h != 0u);
    std::memcpy(&w, &weight_bits, sizeof w);
    const v4i q = (v4i)(raw << 16) >> 16;  // the low half, sign-extended
    t = __builtin_convertvector(q, v4f) * scale;
  }
};

// Reads voxels straight from the slabs of a volume in host-visible memory, through one of the
// voxel loaders above: the only place that knows the layout.
template <typename Voxels>
struct SlabSource {
  std::span<const void* const> slabs;
  int64_t planes_per_slab;
  int64_t plane_voxels;
  Voxels voxels;
  struct Plane {
    const std::byte* base;
  };
  Plane plane(int64_t i) const {
    const int64_t slab = i / planes_per_slab;  // once per plane, not per voxel
    const auto* base = static_cast<const std::byte*>(slabs[static_cast<size_t>(slab)]);
    return {base + (i - slab * planes_per_slab) * plane_voxels * Voxels::kBytes};
  }
  void read(const Plane& p, int64_t v, float& tsdf, float& w) const {
    voxels.load(p.base + v * Voxels::kBytes, tsdf, w);
  }
  template <int N>
  void load4(const Plane& p, int64_t v, int64_t s, int c0, v4f& t, v4f& w) const {
    voxels.template load4<N>(p.base, v, s, c0, t, w);
  }
};

// A voxel's value is usable when it was observed (weight > 0) with a finite tsdf and, if asked,
// is not truncated at ±μ (|tsdf| ≥ μ(1 − kTruncatedRelativeTolerance) in double). In float this
// is exactly weight > 0 && |tsdf| < limit, with limit = +∞ (rejects ∞ and NaN) or the smallest
// float ≥ the double threshold (so the comparison agrees with the double one for every float).
inline float usable_limit(double truncated_at_m, bool truncated_unobserved) {
  if (!truncated_unobserved) return std::numeric_limits<float>::infinity();
  float limit = static_cast<float>(truncated_at_m);
  if (double(limit) < truncated_at_m) limit = std::nextafter(limit, std::numeric_limits<float>::infinity());
  return limit;
}

inline bool usable_voxel(float tsdf_m, float weight, float limit) {
  return (weight > 0.0f) & (std::abs(tsdf_m) < limit);
}

}  // namespace forcefield::forces_detail
