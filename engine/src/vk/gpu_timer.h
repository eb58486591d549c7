#pragma once
// Private: the device time between two points of one command buffer, from a pair of timestamp
// queries. Every pass that reports its GPU time (integration, force query, bandwidth probe) uses
// this one; on a device without compute timestamps it records nothing and reports nothing.
// Threading: as the command buffer it is recorded into (one thread at a time).
#include <optional>

#include "vk/engine_impl.h"

namespace forcefield::vk_detail {

class GpuTimer {
 public:
  explicit GpuTimer(EngineImpl& engine);

  /// Records the start (top of pipe) and the end (bottom of pipe) timestamps into `cmd`.
  void begin(const vk::raii::CommandBuffer& cmd) const;
  void end(const vk::raii::CommandBuffer& cmd) const;

  /// Seconds between begin() and end() of the last submitted recording, once it has completed;
  /// nothing when the device has no timestamps or the results are not (yet) available.
  std::optional<double> elapsed_s() const;

 private:
  vk::raii::QueryPool pool_{nullptr};
  double period_ns_ = 0;
};

}  // namespace forcefield::vk_detail
