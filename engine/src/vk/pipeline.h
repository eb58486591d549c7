#pragma once
// Private: a compute pipeline with its descriptor-set layout (storage buffers unless told
// otherwise, bindings 0..n−1) and one push-constant range, built from SPIR-V words embedded at build time.
#include <cstdint>
#include <span>

#include "vk/engine_impl.h"

namespace forcefield::vk_detail {

class ComputePipeline {
 public:
  /// binding_counts[b] = descriptor count of binding b (1, or an array size); binding_types[b]
  /// its descriptor type (storage buffer when binding_types is empty or shorter);
  /// specialization[i] = the value of the shader's 32-bit specialization constant constant_id = i.
  ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv, std::span<const uint32_t> binding_counts,
                  uint32_t push_constant_bytes, std::span<const vk::DescriptorType> binding_types = {},
                  std::span<const uint32_t> specialization = {});

  const vk::raii::DescriptorSetLayout& set_layout() const { return set_layout_; }
  const vk::raii::PipelineLayout& layout() const { return layout_; }
  const vk::raii::Pipeline& pipeline() const { return pipeline_; }

 private:
  vk::raii::DescriptorSetLayout set_layout_{nullptr};
  vk::raii::PipelineLayout layout_{nullptr};
  vk::raii::ShaderModule module_{nullptr};
  vk::raii::Pipeline pipeline_{nullptr};
};

}  // namespace forcefield::vk_detail
