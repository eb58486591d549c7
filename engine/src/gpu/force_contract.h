#pragma once
// Private: the C++ side of the force pass's GLSL↔C++ contract. shaders/shared_types.h holds the
// GPU structs, binding numbers and constants (and asserts the structs' std430 offsets); this
// header, where the public force.h and the shader constants are both visible, asserts that every
// mirrored enum value and bound is equal, and gives the one table of descriptor bindings from
// which force_query.cpp derives the set layout, the pool sizes, the device-limit check and the
// descriptor writes.
#include <array>
#include <cstdint>

#include "forcefield/force.h"
#include "forcefield/tsdf_volume.h"
#include "shared_types.h"
#include "vk/vk_common.h"

namespace forcefield::gpu {

// Bounds.
static_assert(kForceMaxN == uint32_t(kMaxNeighbourhoodSize), "shader and CPU neighbourhood bounds differ");
static_assert(kForceMaxCells == uint32_t(kMaxNeighbourhoodCells), "shader and CPU neighbourhood cell counts differ");
static_assert(kForceMaxSlabs == uint32_t(kMaxVolumeSlabs), "shader and volume slab bounds differ");

// FillRule ↔ kFill*, ForceClamp ↔ kClamp*, DistanceSampling ↔ kDistance* (the push constant
// carries the enum's value).
static_assert(kFillNearestSource == uint32_t(FillRule::kNearestSource) &&
                  kFillMinArrival == uint32_t(FillRule::kMinArrival) && kFillPlaneFit == uint32_t(FillRule::kPlaneFit),
              "fill rules differ between shader and CPU");
static_assert(kClampHard == uint32_t(ForceClamp::kHard) && kClampTanh == uint32_t(ForceClamp::kTanh),
              "force clamps differ between shader and CPU");
static_assert(kDistanceTrilinear == uint32_t(DistanceSampling::kTrilinear) &&
                  kDistanceNearest == uint32_t(DistanceSampling::kNearest),
              "distance samplings differ between shader and CPU");

// force_status ↔ kStatus* (the shader writes the bits the host reports unchanged).
static_assert(kStatusOk == force_status::kOk && kStatusOutsideVolume == force_status::kOutsideVolume &&
                  kStatusInsufficientlyObserved == force_status::kInsufficientlyObserved &&
                  kStatusInsideObject == force_status::kInsideObject &&
                  kStatusZeroGradient == force_status::kZeroGradient &&
                  kStatusDistanceFallback == force_status::kDistanceFallback,
              "status bits differ between shader and CPU");

/// One descriptor binding of the force pipeline.
struct ForceBinding {
  uint32_t binding;
  vk::DescriptorType type;
  uint32_t count;  // descriptors in the binding (an array for the slabs)
};

/// Every binding of force.comp, in binding order (ComputePipeline numbers bindings 0 … n−1).
inline constexpr std::array<ForceBinding, 4> kForceBindings{{
    {kForceBindingPoints, vk::DescriptorType::eStorageBuffer, 1},
    {kForceBindingResults, vk::DescriptorType::eStorageBuffer, 1},
    {kForceBindingKernels, vk::DescriptorType::eStorageBuffer, 1},
    {kForceBindingSlabs, vk::DescriptorType::eStorageBuffer, kForceMaxSlabs},
}};

constexpr bool force_bindings_in_order() {
  for (uint32_t b = 0; b < kForceBindings.size(); ++b) {
    if (kForceBindings[b].binding != b) return false;
  }
  return true;
}
static_assert(force_bindings_in_order(), "kForceBindings must list bindings 0 … n−1 in order");

/// The table's descriptor counts and types, in binding order (ComputePipeline's arguments).
inline constexpr auto kForceBindingCounts = [] {
  std::array<uint32_t, kForceBindings.size()> counts{};
  for (size_t b = 0; b < kForceBindings.size(); ++b) counts[b] = kForceBindings[b].count;
  return counts;
}();
inline constexpr auto kForceBindingTypes = [] {
  std::array<vk::DescriptorType, kForceBindings.size()> types{};
  for (size_t b = 0; b < kForceBindings.size(); ++b) types[b] = kForceBindings[b].type;
  return types;
}();

/// Descriptors of one type over the whole table (pool sizes, the per-stage device limit).
constexpr uint32_t force_descriptor_count(vk::DescriptorType type) {
  uint32_t n = 0;
  for (const ForceBinding& b : kForceBindings) n += b.type == type ? b.count : 0u;
  return n;
}

/// The binding's type, looked up in the table (for the descriptor writes).
constexpr vk::DescriptorType force_binding_type(uint32_t binding) { return kForceBindings[binding].type; }

}  // namespace forcefield::gpu
