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
  if (q.op == ControlOp::kRegisterSet) {
    const SetRegistration& g = q.registration;
    if (g.name.empty() || g.name.size() > kMaxSetNameBytes) __builtin_trap();
    if (g.points_L.empty() || g.points_L.size() > kMaxSetPoints) __builtin_trap();
    for (const auto& pt : g.points_L) {
      for (const double c : pt) {
        if (!std::isfinite(c) || std::abs(c) > kMaxSetExtentM) __builtin_trap();
      }
    }
    double qn = 0;
    for (const double c : g.q_L_R) qn += c * c;
    if (!(std::abs(qn - 1.0) < 1e-9)) __builtin_trap();
  }
  if (q.op == ControlOp::kUnregisterSet && q.generation == 0) __builtin_trap();
  return 0;
}
