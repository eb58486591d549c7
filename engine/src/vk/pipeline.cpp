#include "vk/pipeline.h"

#include <vector>

namespace forcefield::vk_detail {

ComputePipeline::ComputePipeline(EngineImpl& engine, std::span<const uint32_t> spirv,
                                 std::span<const uint32_t> binding_counts, uint32_t push_constant_bytes) {
  vk_call("create compute pipeline", [&] {
    std::vector<vk::DescriptorSetLayoutBinding> bindings;
    for (uint32_t b = 0; b < binding_counts.size(); ++b) {
      bindings.emplace_back(b, vk::DescriptorType::eStorageBuffer, binding_counts[b], vk::ShaderStageFlagBits::eCompute);
    }
    set_layout_ = vk::raii::DescriptorSetLayout(engine.device, vk::DescriptorSetLayoutCreateInfo({}, bindings));
    const vk::PushConstantRange range(vk::ShaderStageFlagBits::eCompute, 0, push_constant_bytes);
    const vk::DescriptorSetLayout set_layout = *set_layout_;
    layout_ = vk::raii::PipelineLayout(engine.device, vk::PipelineLayoutCreateInfo({}, set_layout, range));
    module_ = vk::raii::ShaderModule(engine.device, vk::ShaderModuleCreateInfo({}, spirv.size_bytes(), spirv.data()));
    const vk::PipelineShaderStageCreateInfo stage({}, vk::ShaderStageFlagBits::eCompute, *module_, "main");
    pipeline_ = vk::raii::Pipeline(engine.device, nullptr, vk::ComputePipelineCreateInfo({}, stage, *layout_));
  });
}

}  // namespace forcefield::vk_detail
