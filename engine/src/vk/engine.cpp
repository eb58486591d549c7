// Instance, headless device selection, validation messenger.
#include "forcefield/engine.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdlib>
#include <sstream>
#include <tuple>
#include <utility>

#include <spdlog/spdlog.h>

#include "vk/engine_impl.h"

namespace forcefield {
namespace {

using vk_detail::EngineImpl;

constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";
constexpr uint32_t kRequiredApiVersion = VK_API_VERSION_1_1;
// A device must at least hold one x-plane of a small volume in a binding and fit our push
// constants; everything else is sized from its limits.
constexpr uint32_t kRequiredPushConstantBytes = 128;

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool env_flag(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr && std::string(v) != "" && std::string(v) != "0";
}

std::string version_string(uint32_t v) {
  return std::to_string(VK_API_VERSION_MAJOR(v)) + "." + std::to_string(VK_API_VERSION_MINOR(v)) + "." +
         std::to_string(VK_API_VERSION_PATCH(v));
}

int type_rank(vk::PhysicalDeviceType t) {
  switch (t) {
    case vk::PhysicalDeviceType::eDiscreteGpu: return 0;
    case vk::PhysicalDeviceType::eIntegratedGpu: return 1;
    case vk::PhysicalDeviceType::eVirtualGpu: return 2;
    case vk::PhysicalDeviceType::eCpu: return 3;
    default: return 4;
  }
}

DeviceType device_type(vk::PhysicalDeviceType t) {
  switch (t) {
    case vk::PhysicalDeviceType::eDiscreteGpu: return DeviceType::kDiscreteGpu;
    case vk::PhysicalDeviceType::eIntegratedGpu: return DeviceType::kIntegratedGpu;
    case vk::PhysicalDeviceType::eVirtualGpu: return DeviceType::kVirtualGpu;
    case vk::PhysicalDeviceType::eCpu: return DeviceType::kCpu;
    default: return DeviceType::kOther;
  }
}

VKAPI_ATTR VkBool32 VKAPI_CALL on_validation_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                     VkDebugUtilsMessageTypeFlagsEXT /*types*/,
                                                     const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
  auto* log = static_cast<vk_detail::ValidationLog*>(user);
  const std::string text = data && data->pMessage ? data->pMessage : "(no message)";
  const bool is_error = (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) != 0;
  if (is_error) {
    spdlog::error("vulkan validation: {}", text);
  } else {
    spdlog::warn("vulkan validation: {}", text);
  }
  std::lock_guard lock(log->mutex);
  log->messages.push_back(std::string(is_error ? "error: " : "warning: ") + text);
  return VK_FALSE;
}

vk::DebugUtilsMessengerCreateInfoEXT messenger_info(vk_detail::ValidationLog* log) {
  return vk::DebugUtilsMessengerCreateInfoEXT(
      {}, vk::DebugUtilsMessageSeverityFlagBitsEXT::eWarning | vk::DebugUtilsMessageSeverityFlagBitsEXT::eError,
      vk::DebugUtilsMessageTypeFlagBitsEXT::eGeneral | vk::DebugUtilsMessageTypeFlagBitsEXT::eValidation |
          vk::DebugUtilsMessageTypeFlagBitsEXT::ePerformance,
      &on_validation_message, log);
}

std::optional<uint32_t> compute_queue_family(const vk::raii::PhysicalDevice& pd) {
  const auto families = pd.getQueueFamilyProperties();
  // Prefer a compute family without graphics (a dedicated compute queue), else any with compute.
  std::optional<uint32_t> any;
  for (uint32_t i = 0; i < families.size(); ++i) {
    if (!(families[i].queueFlags & vk::QueueFlagBits::eCompute)) continue;
    if (!(families[i].queueFlags & vk::QueueFlagBits::eGraphics)) return i;
    if (!any) any = i;
  }
  return any;
}

/// A second compute-capable queue besides index 0 of `main_family`: (family, index).
std::optional<std::pair<uint32_t, uint32_t>> second_compute_queue(const vk::raii::PhysicalDevice& pd,
                                                                  uint32_t main_family) {
  const auto families = pd.getQueueFamilyProperties();
  if (main_family < families.size() && families[main_family].queueCount >= 2) return std::pair{main_family, 1u};
  for (uint32_t i = 0; i < families.size(); ++i) {
    if (i != main_family && families[i].queueCount >= 1 && (families[i].queueFlags & vk::QueueFlagBits::eCompute)) {
      return std::pair{i, 0u};
    }
  }
  return std::nullopt;
}

DeviceInfo describe(const vk::raii::PhysicalDevice& pd, uint32_t index) {
  DeviceInfo info;
  info.index = index;
  const auto props = pd.getProperties();
  info.name = props.deviceName.data();
  info.type = device_type(props.deviceType);
  info.api_version = version_string(props.apiVersion);
  if (props.apiVersion >= VK_API_VERSION_1_2) {
    const auto chain = pd.getProperties2<vk::PhysicalDeviceProperties2, vk::PhysicalDeviceDriverProperties,
                                         vk::PhysicalDeviceSubgroupProperties>();
    const auto& driver = chain.get<vk::PhysicalDeviceDriverProperties>();
    info.driver_name = driver.driverName.data();
    info.driver_info = driver.driverInfo.data();
    info.limits.subgroup_size = chain.get<vk::PhysicalDeviceSubgroupProperties>().subgroupSize;
  }
  const auto& l = props.limits;
  info.limits.max_storage_buffer_range = l.maxStorageBufferRange;
  info.limits.max_push_constants_size = l.maxPushConstantsSize;
  info.limits.max_compute_workgroup_invocations = l.maxComputeWorkGroupInvocations;
  info.limits.max_per_stage_storage_buffers = l.maxPerStageDescriptorStorageBuffers;
  info.limits.min_storage_buffer_offset_alignment = l.minStorageBufferOffsetAlignment;
  info.limits.max_texel_buffer_elements = l.maxTexelBufferElements;
  info.limits.timestamp_period_ns = l.timestampPeriod;
  info.limits.timestamps = l.timestampComputeAndGraphics == VK_TRUE;
  info.shader_int64 = pd.getFeatures().shaderInt64 == VK_TRUE;
  if (const auto family = compute_queue_family(pd))
    info.second_compute_queue = second_compute_queue(pd, *family).has_value();
  // Vulkan 1.1 core: maxMemoryAllocationSize; maintenance4 (1.3): maxBufferSize.
  const auto chain = pd.getProperties2<vk::PhysicalDeviceProperties2, vk::PhysicalDeviceMaintenance3Properties>();
  info.limits.max_memory_allocation_size =
      chain.get<vk::PhysicalDeviceMaintenance3Properties>().maxMemoryAllocationSize;
  info.limits.max_buffer_size = info.limits.max_memory_allocation_size;
  if (props.apiVersion >= VK_API_VERSION_1_3) {
    const auto chain4 = pd.getProperties2<vk::PhysicalDeviceProperties2, vk::PhysicalDeviceMaintenance4Properties>();
    info.limits.max_buffer_size = chain4.get<vk::PhysicalDeviceMaintenance4Properties>().maxBufferSize;
  }
  const auto mem = pd.getMemoryProperties();
  for (uint32_t h = 0; h < mem.memoryHeapCount; ++h) {
    if (mem.memoryHeaps[h].flags & vk::MemoryHeapFlagBits::eDeviceLocal) {
      info.limits.device_local_heap_bytes =
          std::max<uint64_t>(info.limits.device_local_heap_bytes, mem.memoryHeaps[h].size);
    }
  }
  if (info.limits.device_local_heap_bytes == 0 && mem.memoryHeapCount > 0) {
    info.limits.device_local_heap_bytes = mem.memoryHeaps[0].size;
  }
  // Suitability.
  std::vector<std::string> reasons;
  if (props.apiVersion < kRequiredApiVersion) reasons.push_back("Vulkan " + info.api_version + " < 1.1");
  if (!compute_queue_family(pd)) reasons.push_back("no compute queue");
  if (l.maxPushConstantsSize < kRequiredPushConstantBytes) {
    reasons.push_back("maxPushConstantsSize " + std::to_string(l.maxPushConstantsSize) + " < 128");
  }
  if (l.maxComputeWorkGroupInvocations < 256) reasons.push_back("maxComputeWorkGroupInvocations < 256");
  std::ostringstream os;
  for (size_t i = 0; i < reasons.size(); ++i) os << (i ? "; " : "") << reasons[i];
  info.rejection = os.str();
  info.suitable = reasons.empty();
  return info;
}

vk::raii::Instance make_instance(const vk::raii::Context& context, bool validation, vk_detail::ValidationLog* log) {
  vk::ApplicationInfo app("forcefield", VK_MAKE_API_VERSION(0, 0, 1, 0), "forcefield", VK_MAKE_API_VERSION(0, 0, 1, 0),
                          kRequiredApiVersion);
  std::vector<const char*> layers;
  std::vector<const char*> extensions;
  if (validation) {
    const auto available = context.enumerateInstanceLayerProperties();
    const bool has_layer = std::any_of(available.begin(), available.end(), [](const vk::LayerProperties& p) {
      return std::string(p.layerName.data()) == kValidationLayer;
    });
    if (!has_layer) {
      throw Error(ErrorCode::kNoSuitableDevice,
                  "validation requested but VK_LAYER_KHRONOS_validation is not installed "
                  "(Debian package vulkan-validationlayers)");
    }
    layers.push_back(kValidationLayer);
    extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }
  vk::InstanceCreateInfo info({}, &app, layers, extensions);
  auto dbg = messenger_info(log);
  if (validation) info.pNext = &dbg;  // also report problems during instance creation
  return vk_detail::vk_call("vkCreateInstance", [&] { return vk::raii::Instance(context, info); });
}

}  // namespace

const char* to_string(DeviceType type) noexcept {
  switch (type) {
    case DeviceType::kDiscreteGpu: return "discrete GPU";
    case DeviceType::kIntegratedGpu: return "integrated GPU";
    case DeviceType::kVirtualGpu: return "virtual GPU";
    case DeviceType::kCpu: return "CPU";
    case DeviceType::kOther: break;
  }
  return "other";
}

uint32_t vk_detail::EngineImpl::find_memory_type(uint32_t type_bits, vk::MemoryPropertyFlags required,
                                                 vk::MemoryPropertyFlags preferred) const {
  std::optional<uint32_t> fallback;
  for (uint32_t i = 0; i < memory_properties.memoryTypeCount; ++i) {
    if (!(type_bits & (1u << i))) continue;
    const auto flags = memory_properties.memoryTypes[i].propertyFlags;
    if ((flags & required) != required) continue;
    if ((flags & preferred) == preferred) return i;
    if (!fallback) fallback = i;
  }
  if (!fallback) throw Error(ErrorCode::kDeviceLimit, "no memory type with the required properties");
  return *fallback;
}

std::vector<DeviceInfo> enumerate_devices(const EngineOptions& options) {
  vk::raii::Context context;
  vk_detail::ValidationLog log;
  auto instance = make_instance(context, false, &log);
  const vk::raii::PhysicalDevices devices(instance);
  std::string wanted = options.device_substring;
  if (wanted.empty() && std::getenv("FORCEFIELD_DEVICE")) wanted = std::getenv("FORCEFIELD_DEVICE");
  std::vector<DeviceInfo> out;
  for (uint32_t i = 0; i < devices.size(); ++i) {
    DeviceInfo info = describe(devices[i], i);
    if (info.suitable && !wanted.empty() && lower(info.name).find(lower(wanted)) == std::string::npos) {
      info.suitable = false;
      info.rejection = "name does not contain '" + wanted + "'";
    }
    out.push_back(std::move(info));
  }
  return out;
}

Engine::Engine(const EngineOptions& options) : impl_(std::make_unique<EngineImpl>()) {
  EngineImpl& e = *impl_;
  e.options = options;
  if (env_flag("FORCEFIELD_VALIDATION")) e.options.enable_validation = true;
  if (e.options.device_substring.empty() && std::getenv("FORCEFIELD_DEVICE")) {
    e.options.device_substring = std::getenv("FORCEFIELD_DEVICE");
  }
  const bool validation = e.options.enable_validation;
  e.instance = make_instance(e.context, validation, &e.validation);
  if (validation) {
    e.messenger = vk_detail::vk_call("vkCreateDebugUtilsMessengerEXT", [&] {
      return vk::raii::DebugUtilsMessengerEXT(e.instance, messenger_info(&e.validation));
    });
  }
  const vk::raii::PhysicalDevices devices(e.instance);
  std::optional<uint32_t> best;
  int best_rank = 1 << 30;
  std::vector<DeviceInfo> candidates;
  const std::string wanted = lower(e.options.device_substring);
  for (uint32_t i = 0; i < devices.size(); ++i) {
    DeviceInfo info = describe(devices[i], i);
    if (info.suitable && !wanted.empty() && lower(info.name).find(wanted) == std::string::npos) {
      info.suitable = false;
      info.rejection = "name does not contain '" + e.options.device_substring + "'";
    }
    const int rank = type_rank(devices[i].getProperties().deviceType);
    if (info.suitable && rank < best_rank) {
      best = i;
      best_rank = rank;
    }
    candidates.push_back(std::move(info));
  }
  if (!best) {
    std::ostringstream os;
    os << "no suitable Vulkan device";
    if (candidates.empty()) os << ": no Vulkan devices found (is mesa-vulkan-drivers installed?)";
    for (const auto& c : candidates)
      os << "\n  [" << c.index << "] " << c.name << " (" << to_string(c.type) << "): " << c.rejection;
    throw Error(ErrorCode::kNoSuitableDevice, os.str());
  }
  e.physical_device = devices[*best];
  e.info = candidates[*best];
  if (e.options.max_storage_buffer_range_override > 0) {
    e.info.limits.max_storage_buffer_range =
        std::min(e.info.limits.max_storage_buffer_range, e.options.max_storage_buffer_range_override);
  }
  e.queue_family = *compute_queue_family(e.physical_device);
  e.memory_properties = e.physical_device.getMemoryProperties();
  // The force pass's queue: a second compute queue where there is one (untested on hardware:
  // lavapipe has a single queue, and this path then creates exactly what it did before).
  bool second = false;
  uint32_t second_family = 0, second_index = 0;
  if (e.options.use_second_queue) {
    if (const auto found = second_compute_queue(e.physical_device, e.queue_family)) {
      second = true;
      std::tie(second_family, second_index) = *found;
    }
  }
  const std::array<float, 2> priorities{1.0f, 1.0f};
  std::vector<vk::DeviceQueueCreateInfo> queue_infos{vk::DeviceQueueCreateInfo(
      {}, e.queue_family, second && second_family == e.queue_family ? 2u : 1u, priorities.data())};
  if (second && second_family != e.queue_family) {
    queue_infos.emplace_back(vk::DeviceQueueCreateFlags{}, second_family, 1u, priorities.data());
  }
  if (!e.options.use_shader_int64) e.info.shader_int64 = false;
  vk::PhysicalDeviceFeatures features{};
  features.shaderInt64 = e.info.shader_int64 ? VK_TRUE : VK_FALSE;
  vk::DeviceCreateInfo device_info({}, queue_infos, {}, {}, &features);
  e.device = vk_detail::vk_call("vkCreateDevice", [&] { return vk::raii::Device(e.physical_device, device_info); });
  e.queue = vk::raii::Queue(e.device, e.queue_family, 0);
  if (second) {
    e.separate_query_queue = true;
    e.query_queue_family = second_family;
    e.query_queue = vk::raii::Queue(e.device, second_family, second_index);
  }
  spdlog::debug("forcefield: using device [{}] {} ({}, {})", e.info.index, e.info.name, to_string(e.info.type),
                e.info.driver_info);
}

Engine::~Engine() = default;

const DeviceInfo& Engine::device() const { return impl_->info; }
const EngineOptions& Engine::options() const { return impl_->options; }
bool Engine::separate_query_queue() const { return impl_->separate_query_queue; }
bool Engine::validation_enabled() const { return impl_->options.enable_validation; }

std::vector<std::string> Engine::validation_messages() const {
  std::lock_guard lock(impl_->validation.mutex);
  return impl_->validation.messages;
}
size_t Engine::validation_message_count() const {
  std::lock_guard lock(impl_->validation.mutex);
  return impl_->validation.messages.size();
}
void Engine::clear_validation_messages() {
  std::lock_guard lock(impl_->validation.mutex);
  impl_->validation.messages.clear();
}

}  // namespace forcefield
