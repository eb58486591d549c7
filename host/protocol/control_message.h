#pragma once
// The control plane's requests (docs/protocol.md, "Control requests"): one UTF-8 JSON object per
// request message, e.g. {"v": 1, "op": "status"}. decode_control_request() bounds the size
// (kMaxControlRequestBytes) and the nesting depth before parsing, refuses unknown operations and
// unknown or mistyped fields, and range-checks every number; it never throws.
// Threading: a free function on caller-owned bytes; safe from any number of threads.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace forcefield::protocol {

inline constexpr int kControlVersion = 1;
inline constexpr size_t kMaxControlRequestBytes = 64 * 1024;
inline constexpr int kMaxControlNesting = 4;          // {"op":…, "params": {…}} needs 2
inline constexpr size_t kMaxControlPathBytes = 4096;  // PATH_MAX
/// register_set: points per set and name length (docs/protocol.md, the real-time segment's slots).
inline constexpr size_t kMaxSetPoints = 64;
inline constexpr size_t kMaxSetNameBytes = 31;
/// register_set: |p_L| and |t_L_R| at most this (metres): a control point is on a robot link.
inline constexpr double kMaxSetExtentM = 10.0;

enum class ControlOp { kStatus, kReset, kSave, kStop, kSetForceParams, kRegisterSet, kUnregisterSet };
const char* to_string(ControlOp op);

/// Force parameters a client may change at run time (each absent = unchanged). The ranges are the
/// ones validate(ForceParams) enforces; the service still calls it on the merged parameters.
struct ForceParamsUpdate {
  std::optional<int> n;                         // neighbourhood size, odd, 3..15
  std::optional<int> step;                      // sampling step s, 1..64
  std::optional<double> sigma_samples;          // Gaussian σ in samples, (0, 15]
  std::optional<double> min_observed_fraction;  // v, (0, 1]
  std::optional<double> f_max;                  // F_max of Ψ in 1/m, (0, 1e6]
};

/// A control-point set fixed in a link frame L (register_set).
struct SetRegistration {
  std::string name;                                 // 1..kMaxSetNameBytes of [A-Za-z0-9_.-]
  std::vector<std::array<double, 3>> points_L;      // 1..kMaxSetPoints points in L, metres
  std::array<double, 3> t_L_R{0.0, 0.0, 0.0};       // origin of the wrench frame R in L, metres
  std::array<double, 4> q_L_R{0.0, 0.0, 0.0, 1.0};  // rotation of R in L (x, y, z, w), normalised
  uint32_t pid = 0;                                 // the client's process id (0 = not given)
};

struct ControlRequest {
  ControlOp op = ControlOp::kStatus;
  std::string save_dir;          // kSave: the target folder (written atomically)
  ForceParamsUpdate params;      // kSetForceParams
  SetRegistration registration;  // kRegisterSet
  uint32_t set = 0;              // kUnregisterSet: the slot
  uint32_t generation = 0;       // kUnregisterSet: the slot's generation
};

struct DecodeControlResult {
  std::optional<ControlRequest> request;  // set when valid
  std::string error;                      // why not, naming the field (empty when valid)
  bool ok() const { return request.has_value(); }
};

DecodeControlResult decode_control_request(std::span<const std::byte> message);

}  // namespace forcefield::protocol
