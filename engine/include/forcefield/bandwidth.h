#pragma once
// Memory-bandwidth probe of an Engine's device: the "machine limit" that the benchmarks express
// fusion's effective bandwidth against (benchmarks/fusion/, docs/bench.md).
// Thread safety: any thread, concurrently with other work on the engine (its submits take the
// engine's queue lock); it makes and frees its own buffers and commands.

#include <cstdint>

#include "forcefield/engine.h"

namespace forcefield {

/// Device-to-device copy bandwidth in GB/s (1e9 bytes per second), counted as bytes read plus
/// bytes written (2·bytes per copy), the way STREAM's copy kernel counts.
///
/// Allocates two device-local buffers of `bytes`, fills both (so a CPU-backed device such as
/// lavapipe has touched every page), makes one untimed warm-up copy, then `repeats` copies with
/// vkCmdCopyBuffer, each in its own submission bracketed by GPU timestamps, and returns the rate
/// of the fastest one. Where the queue has no timestamps it times host wall clock from submit to
/// fence instead (which includes the submission overhead). Frees everything before returning.
///
/// Throws Error{kInvalidArgument} for bytes == 0 or not a multiple of 4, or repeats < 1;
/// Error{kDeviceLimit} when one buffer of `bytes` exceeds maxBufferSize or
/// maxMemoryAllocationSize, or the two exceed the largest device-local heap; Error{kVulkan} /
/// Error{kTimeout} as for any GPU work.
double measure_device_copy_bandwidth_gbps(Engine& engine, uint64_t bytes, int repeats);

}  // namespace forcefield
