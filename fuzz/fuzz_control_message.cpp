// libFuzzer target of the control plane's request decoder (host/protocol/control_message.h): any
// bytes are either refused with a reason or decode to a request within its documented ranges.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>

#include "protocol/control_message.h"

using namespace forcefield::protocol;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const DecodeControlResult r = decode_control_request(std::as_bytes(std::span<const uint8_t>(data, size)));
  if (!r.ok()) {
    if (r.error.empty()) __builtin_trap();
    return 0;
  }
  const ControlRequest& q = *r.request;
  if (q.op == ControlOp::kSave && (q.save_dir.empty() || q.save_dir.size() > kMaxControlPathBytes)) __builtin_trap();
  const ForceParamsUpdate& p = q.params;
  if (p.n && (*p.n < 3 || *p.n > 15 || *p.n % 2 == 0)) __builtin_trap();
  if (p.step && (*p.step < 1 || *p.step > 64)) __builtin_trap();
  if (p.sigma_samples && !(std::isfinite(*p.sigma_samples) && *p.sigma_samples > 0)) __builtin_trap();
  if (p.min_observed_fraction && !(*p.min_observed_fraction > 0 && *p.min_observed_fraction <= 1)) __builtin_trap();
  if (p.f_max && !(std::isfinite(*p.f_max) && *p.f_max > 0)) __builtin_trap();
  return 0;
}
