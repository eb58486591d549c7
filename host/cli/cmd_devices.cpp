#include <cstdio>

#include "cli/commands.h"
#include "cli/option_types.h"
#include "forcefield/engine.h"

namespace forcefield::cli {

int cmd_devices(const std::vector<std::string>& argv) {
  auto app = make_command_app("devices", "List Vulkan devices and the limits that size forcefield's resources.");
  EngineOptions options;
  add_text(*app, "--device", options.device_substring, "SUBSTRING",
           "mark only devices whose name contains SUBSTRING as selectable");
  if (!parse_command_line(*app, argv)) return 0;
  const auto devices = enumerate_devices(options);
  if (devices.empty()) {
    std::printf("no Vulkan devices found (install mesa-vulkan-drivers for lavapipe)\n");
    return 1;
  }
  auto mib = [](uint64_t b) { return static_cast<double>(b) / (1024.0 * 1024.0); };
  for (const auto& d : devices) {
    std::printf("[%u] %s\n", d.index, d.name.c_str());
    std::printf("    type: %s   Vulkan %s   driver: %s %s\n", to_string(d.type), d.api_version.c_str(),
                d.driver_name.c_str(), d.driver_info.c_str());
    std::printf("    maxStorageBufferRange: %.1f MiB   maxMemoryAllocationSize: %.1f MiB   maxBufferSize: %.1f MiB\n",
                mib(d.limits.max_storage_buffer_range), mib(d.limits.max_memory_allocation_size),
                mib(d.limits.max_buffer_size));
    std::printf("    device-local heap: %.1f MiB   maxPushConstantsSize: %u B   maxComputeWorkGroupInvocations: %u\n",
                mib(d.limits.device_local_heap_bytes), d.limits.max_push_constants_size,
                d.limits.max_compute_workgroup_invocations);
    std::printf("    subgroup size: %u   storage buffers per stage: %u   timestamps: %s (%.3f ns/tick)\n",
                d.limits.subgroup_size, d.limits.max_per_stage_storage_buffers, d.limits.timestamps ? "yes" : "no",
                d.limits.timestamp_period_ns);
    std::printf("    suitable: %s%s%s\n", d.suitable ? "yes" : "no", d.suitable ? "" : " — ", d.rejection.c_str());
  }
  return 0;
}

}  // namespace forcefield::cli
