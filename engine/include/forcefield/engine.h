#pragma once
// The Engine owns the Vulkan instance, the chosen device and its compute queue. There is no
// global GPU state: tests create isolated engines. Device selection is headless (no surface,
// no display): discrete GPU > integrated GPU > virtual GPU > CPU (lavapipe), or the first
// device whose name contains a substring (EngineOptions::device_substring, else the
// FORCEFIELD_DEVICE environment variable). When nothing is suitable the error lists every
// candidate and why it was rejected (as vk-bootstrap does).
//
// Thread safety: once constructed, an Engine may be used from any number of threads: device(),
// options() and separate_query_queue() only read; the validation-message calls take a lock; and
// every submit to a queue holds that queue's lock, so the objects made from one engine (volumes,
// integrators, queries, the bandwidth probe) may run on different threads at once — each object
// one thread at a time, as its own header says. Construct and destroy the engine on one thread,
// after every object made from it is gone. enumerate_devices() may run on any thread (it makes
// an instance of its own). Tested in tests/engine/test_threading.cpp (TwoThreadsShareOneEngine…).

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace forcefield {

/// The device limits that size forcefield's resources, read once at device selection.
struct DeviceLimits {
  uint64_t max_storage_buffer_range = 0;    // bytes one storage-buffer binding may cover
  uint64_t max_memory_allocation_size = 0;  // bytes one allocation may have
  uint64_t max_buffer_size = 0;             // bytes one VkBuffer may have
  uint64_t device_local_heap_bytes = 0;     // largest device-local heap
  uint32_t max_push_constants_size = 0;     // bytes
  uint32_t max_compute_workgroup_invocations = 0;
  uint32_t max_per_stage_storage_buffers = 0;
  uint32_t subgroup_size = 0;
  uint64_t min_storage_buffer_offset_alignment = 0;
  uint64_t max_texel_buffer_elements = 0;  // integration reads depth as a texel buffer
  bool timestamps = false;                 // compute queue supports timestamps
  double timestamp_period_ns = 0;          // ns per timestamp tick
};

/// Kind of Vulkan physical device, in the order device selection prefers them.
enum class DeviceType { kDiscreteGpu, kIntegratedGpu, kVirtualGpu, kCpu, kOther };
/// "discrete GPU" | "integrated GPU" | "virtual GPU" | "CPU" | "other" (what `devices` prints).
const char* to_string(DeviceType type) noexcept;

struct DeviceInfo {
  uint32_t index = 0;  // index in vkEnumeratePhysicalDevices order
  std::string name;
  DeviceType type = DeviceType::kOther;
  std::string driver_name;  // e.g. "llvmpipe" (VK_KHR_driver_properties / Vulkan 1.2)
  std::string driver_info;  // e.g. "Mesa 22.3.6 (LLVM 15.0.6)"
  std::string api_version;  // "1.3.230"
  DeviceLimits limits;
  /// shaderInt64: integration then moves a float32 voxel quad (32 bytes) in one access and
  /// writes every float32 voxel as one 64-bit element (what ForceBackend::kHost relies on).
  bool shader_int64 = false;
  /// A second compute-capable queue: queueCount ≥ 2 in the compute family integration uses, or
  /// another family with compute. The engine then gives it to the force pass (Engine::
  /// separate_query_queue()).
  bool second_compute_queue = false;
  bool suitable = false;
  std::string rejection;  // why not suitable (empty when suitable)
};

struct EngineOptions {
  /// Choose the first suitable device whose name contains this (case-insensitive). Empty: use
  /// FORCEFIELD_DEVICE from the environment if set, else the best-ranked device.
  std::string device_substring;
  /// Enable VK_LAYER_KHRONOS_validation and record every warning/error it reports. Requesting
  /// it when the layer is not installed is an error (tests must not silently run without it).
  /// FORCEFIELD_VALIDATION=1 in the environment also enables it.
  bool enable_validation = false;
  /// Upper bound on any fence wait; a GPU job running past it throws Error{kTimeout}.
  std::chrono::milliseconds fence_timeout{std::chrono::minutes(5)};
  /// Testing aid: when > 0, pretend the device's maxStorageBufferRange is at most this many
  /// bytes, so small volumes exercise the multi-slab path that large ones take.
  uint64_t max_storage_buffer_range_override = 0;
  /// Testing aid: false leaves shaderInt64 off even where the device has it, so the 32-bit
  /// integration variant runs (DeviceInfo::shader_int64 then reads false).
  bool use_shader_int64 = true;
  /// Testing aid: false leaves device-local memory unmapped even where it is also host-visible
  /// (lavapipe, unified-memory GPUs), so a volume takes a discrete GPU's paths: read() through a
  /// device copy into a staging buffer, creation by a device fill, forces on the device.
  bool map_device_memory = true;
  /// false keeps every pass on one queue even where the device has a second compute queue
  /// (DeviceInfo::second_compute_queue): the force pass then queues behind integration again.
  bool use_second_queue = true;
};

/// Lists every Vulkan device with its limits and whether/why it is (un)suitable under `options`.
std::vector<DeviceInfo> enumerate_devices(const EngineOptions& options = {});

namespace vk_detail {
struct EngineImpl;
}

class Engine {
 public:
  explicit Engine(const EngineOptions& options = {});
  ~Engine();
  Engine(const Engine&) = delete;
  Engine& operator=(const Engine&) = delete;

  const DeviceInfo& device() const;
  const EngineOptions& options() const;
  /// Whether ForceQuery's device pass has a queue of its own (DeviceInfo::second_compute_queue and
  /// EngineOptions::use_second_queue), so it never waits behind an integration. Untested on
  /// hardware: the project's CI device (lavapipe) has one queue, where this is false.
  bool separate_query_queue() const;

  /// Validation-layer messages (warnings and errors) recorded since creation or the last clear.
  std::vector<std::string> validation_messages() const;
  size_t validation_message_count() const;
  void clear_validation_messages();
  bool validation_enabled() const;

  vk_detail::EngineImpl& impl() { return *impl_; }
  const vk_detail::EngineImpl& impl() const { return *impl_; }

 private:
  std::unique_ptr<vk_detail::EngineImpl> impl_;
};

}  // namespace forcefield
