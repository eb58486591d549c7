#include "vk/pipeline.h"

#include <vector>

namespace forcefield::vk_detail {

ComputePipeline::ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv,
                                 std::span<const uint32_t> binding_counts, uint32_t push_constant_bytes,
                                 std::span<const vk::DescriptorType> binding_types,
                                 std::span<const uint32_t> specialization) {
  vk_call("create compute pipeline", [&] {
    std::vector<vk::DescriptorSetLayoutBinding> bindings;
    for (uint32_t b = 0; b < binding_counts.size(); ++b) {
      const vk::DescriptorType type = b < binding_types.size() ? binding_types[b] : vk::DescriptorType::eStorageBuffer;
      bindings.emplace_back(b, type, binding_counts[b], vk::ShaderStageFlagBits::eCompute);
    }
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
