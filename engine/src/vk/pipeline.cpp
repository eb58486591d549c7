#include "vk/pipeline.h"

#include <algorithm>
#include <vector>

namespace forcefield::vk_detail {

std::vector<vk::DescriptorPoolSize> descriptor_pool_sizes(std::span<const DescriptorBinding> table,
                                                          uint32_t set_count) {
  std::vector<vk::DescriptorPoolSize> sizes;
  for (const auto& b : table) {
    auto it = std::find_if(sizes.begin(), sizes.end(), [&](const auto& s) { return s.type == b.type; });
    if (it == sizes.end()) it = sizes.insert(sizes.end(), vk::DescriptorPoolSize(b.type, 0));
    it->descriptorCount += b.count * set_count;
  }
  return sizes;
}

ComputePipeline::ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv,
                                 std::span<const uint32_t> binding_counts, uint32_t push_constant_bytes,
                                 std::span<const vk::DescriptorType> binding_types,
                                 std::span<const uint32_t> specialization) {
  std::vector<vk::DescriptorSetLayoutBinding> bindings;
  for (uint32_t b = 0; b < binding_counts.size(); ++b) {
    const vk::DescriptorType type = b < binding_types.size() ? binding_types[b] : vk::DescriptorType::eStorageBuffer;
    bindings.emplace_back(b, type, binding_counts[b], vk::ShaderStageFlagBits::eCompute);
  }
  create(engine, spirv, bindings, push_constant_bytes, specialization);
}

ComputePipeline::ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv,
                                 std::span<const DescriptorBinding> table, uint32_t push_constant_bytes,
                                 std::span<const uint32_t> specialization) {
  std::vector<vk::DescriptorSetLayoutBinding> bindings;
  for (const auto& b : table) bindings.emplace_back(b.binding, b.type, b.count, vk::ShaderStageFlagBits::eCompute);
  create(engine, spirv, bindings, push_constant_bytes, specialization);
}

void ComputePipeline::create(EngineImpl& engine, std::span<const uint32_t> spirv,
                             const std::vector<vk::DescriptorSetLayoutBinding>& bindings, uint32_t push_constant_bytes,
                             std::span<const uint32_t> specialization) {
  vk_call("create compute pipeline", [&] {
    set_layout_ = vk::raii::DescriptorSetLayout(engine.device, vk::DescriptorSetLayoutCreateInfo({}, bindings));
    const vk::PushConstantRange range(vk::ShaderStageFlagBits::eCompute, 0, push_constant_bytes);
    const vk::DescriptorSetLayout set_layout = *set_layout_;
    layout_ = vk::raii::PipelineLayout(engine.device, vk::PipelineLayoutCreateInfo({}, set_layout, range));
    module_ = vk::raii::ShaderModule(engine.device, vk::ShaderModuleCreateInfo({}, spirv.size_bytes(), spirv.data()));
    std::vector<vk::SpecializationMapEntry> entries;
    for (uint32_t i = 0; i < specialization.size(); ++i) {
      entries.emplace_back(i, static_cast<uint32_t>(i * sizeof(uint32_t)), sizeof(uint32_t));
    }
    const vk::SpecializationInfo spec_info(static_cast<uint32_t>(entries.size()), entries.data(),
                                           specialization.size_bytes(), specialization.data());
    const vk::PipelineShaderStageCreateInfo stage({}, vk::ShaderStageFlagBits::eCompute, *module_, "main",
                                                  specialization.empty() ? nullptr : &spec_info);
    pipeline_ = vk::raii::Pipeline(engine.device, nullptr, vk::ComputePipelineCreateInfo({}, stage, *layout_));
  });
}

}  // namespace forcefield::vk_detail
