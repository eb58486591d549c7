#pragma once
// Private: a compute pipeline with its descriptor-set layout (storage buffers unless told
// otherwise, bindings 0..n−1) and one push-constant range, built from SPIR-V words embedded at build time.
#include <cstdint>
#include <span>
#include <vector>

#include "vk/engine_impl.h"

namespace forcefield::vk_detail {

/// One binding of a pipeline's descriptor set. A pass writes one constexpr table of these (the
/// binding numbers from shared_types.h): the set layout, the descriptor-pool sizes and the type
/// of each descriptor write all come from it, so a number and its type cannot drift apart.
struct DescriptorBinding {
  uint32_t binding;
  vk::DescriptorType type;
  uint32_t count = 1;
};

/// The type of `binding` in `table` (a binding missing from the table is a programming error:
/// the table is a compile-time constant, so this is evaluated at compile time where it matters).
constexpr vk::DescriptorType descriptor_type(std::span<const DescriptorBinding> table, uint32_t binding) {
  for (const auto& b : table) {
    if (b.binding == binding) return b.type;
  }
  return vk::DescriptorType::eStorageBuffer;
}

/// Pool sizes for `set_count` sets of the layout `table`.
std::vector<vk::DescriptorPoolSize> descriptor_pool_sizes(std::span<const DescriptorBinding> table, uint32_t set_count);

class ComputePipeline {
 public:
  /// binding_counts[b] = descriptor count of binding b (1, or an array size); binding_types[b]
  /// its descriptor type (storage buffer when binding_types is empty or shorter);
  /// specialization[i] = the value of the shader's 32-bit specialization constant constant_id = i.
  ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv, std::span<const uint32_t> binding_counts,
                  uint32_t push_constant_bytes, std::span<const vk::DescriptorType> binding_types = {},
                  std::span<const uint32_t> specialization = {});
  /// The same with the set layout given as a binding table (DescriptorBinding).
  ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv, std::span<const DescriptorBinding> bindings,
                  uint32_t push_constant_bytes, std::span<const uint32_t> specialization = {});

  const vk::raii::DescriptorSetLayout& set_layout() const { return set_layout_; }
  const vk::raii::PipelineLayout& layout() const { return layout_; }
  const vk::raii::Pipeline& pipeline() const { return pipeline_; }

 private:
  void create(EngineImpl& engine, std::span<const uint32_t> spirv,
              const std::vector<vk::DescriptorSetLayoutBinding>& bindings, uint32_t push_constant_bytes,
              std::span<const uint32_t> specialization);

  vk::raii::DescriptorSetLayout set_layout_{nullptr};
  vk::raii::PipelineLayout layout_{nullptr};
  vk::raii::ShaderModule module_{nullptr};
  vk::raii::Pipeline pipeline_{nullptr};
};

}  // namespace forcefield::vk_detail
