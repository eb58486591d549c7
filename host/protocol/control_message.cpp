#include "protocol/control_message.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace forcefield::protocol {

namespace {

DecodeControlResult fail(std::string why) {
  DecodeControlResult r;
  r.error = std::move(why);
  return r;
}

// The deepest nesting of objects/arrays outside strings; checked before nlohmann parses, so no
// input can drive its recursion (or its destructor's) deep.
int nesting_depth(std::string_view text) {
  int depth = 0, deepest = 0;
  bool in_string = false, escaped = false;
  for (const char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '{' || c == '[') {
      deepest = std::max(deepest, ++depth);
    } else if (c == '}' || c == ']') {
      --depth;
    }
  }
  return deepest;
}

// An integer field in [lo, hi]: a JSON integer (not 3.0, not "3").
bool get_int(const nlohmann::json& j, const char* key, int lo, int hi, std::optional<int>& out, std::string& error) {
  const auto& v = j.at(key);
  if (!v.is_number_integer()) {
    error = std::string("params.") + key + " must be an integer";
    return false;
  }
  const long long x = v.get<long long>();
  if (x < lo || x > hi) {
    error = std::string("params.") + key + " = " + std::to_string(x) + " is outside [" + std::to_string(lo) + ", " +
            std::to_string(hi) + "]";
    return false;
  }
  out = static_cast<int>(x);
  return true;
}

// A finite number in (lo, hi] (open_lo) or [lo, hi].
bool get_number(const nlohmann::json& j, const char* key, double lo, double hi, bool open_lo,
                std::optional<double>& out, std::string& error) {
  const auto& v = j.at(key);
  if (!v.is_number()) {
    error = std::string("params.") + key + " must be a number";
    return false;
  }
  const double x = v.get<double>();
  if (!std::isfinite(x) || x > hi || (open_lo ? x <= lo : x < lo)) {
    error = std::string("params.") + key + " = " + std::to_string(x) + " is outside " + (open_lo ? "(" : "[") +
            std::to_string(lo) + ", " + std::to_string(hi) + "]";
    return false;
  }
  out = x;
  return true;
}

// A JSON array of exactly N finite numbers, each |x| ≤ bound.
template <size_t N>
bool get_vector(const nlohmann::json& v, const std::string& name, std::array<double, N>& out, std::string& error) {
  if (!v.is_array() || v.size() != N) {
    error = name + " must be an array of " + std::to_string(N) + " numbers";
    return false;
  }
  for (size_t i = 0; i < N; ++i) {
    if (!v[i].is_number()) {
      error = name + "[" + std::to_string(i) + "] must be a number";
      return false;
    }
    out[i] = v[i].get<double>();
    if (!std::isfinite(out[i])) {
      error = name + "[" + std::to_string(i) + "] must be finite";
      return false;
    }
  }
  return true;
}

double norm(const std::array<double, 3>& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

bool valid_set_name(const std::string& name) {
  if (name.empty() || name.size() > kMaxSetNameBytes) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.' ||
           c == '-';
  });
}

// register_set's fields (docs/protocol.md); fills r.registration, names the field on error.
bool decode_registration(const nlohmann::json& j, ControlRequest& r, std::string& error) {
  SetRegistration& reg = r.registration;
  if (!j.contains("name") || !j["name"].is_string()) return (error = "register_set needs a string field name", false);
  reg.name = j["name"].get<std::string>();
  if (!valid_set_name(reg.name)) {
    error = "name must be 1 to " + std::to_string(kMaxSetNameBytes) + " bytes of [A-Za-z0-9_.-]";
    return false;
  }
  if (!j.contains("points_L") || !j["points_L"].is_array()) {
    return (error = "register_set needs an array field points_L", false);
  }
  const auto& pts = j["points_L"];
  if (pts.empty() || pts.size() > kMaxSetPoints) {
    error = "points_L must hold 1 to " + std::to_string(kMaxSetPoints) + " points, not " + std::to_string(pts.size());
    return false;
  }
  reg.points_L.resize(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    const std::string name = "points_L[" + std::to_string(i) + "]";
    if (!get_vector(pts[i], name, reg.points_L[i], error)) return false;
    if (norm(reg.points_L[i]) > kMaxSetExtentM) {
      error = name + " is farther than " + std::to_string(kMaxSetExtentM) + " m from the link origin";
      return false;
    }
  }
  if (j.contains("T_L_R")) {
    const auto& T = j["T_L_R"];
    if (!T.is_object() || !T.contains("t") || !T.contains("q") || T.size() != 2) {
      return (error = "T_L_R must be an object with exactly the fields t and q", false);
    }
    if (!get_vector(T["t"], "T_L_R.t", reg.t_L_R, error) || !get_vector(T["q"], "T_L_R.q", reg.q_L_R, error)) {
      return false;
    }
    if (norm(reg.t_L_R) > kMaxSetExtentM) {
      return (error = "T_L_R.t is farther than " + std::to_string(kMaxSetExtentM) + " m from the link origin", false);
    }
    const auto& q = reg.q_L_R;
    const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(std::abs(qn - 1.0) <= 1e-3))
      return (error = "T_L_R.q must be a unit quaternion (|q| within 1e-3 of 1)", false);
    for (double& c : reg.q_L_R) c /= qn;
  }
  if (j.contains("pid")) {
    const auto& v = j["pid"];
    if (!v.is_number_integer() || v.get<long long>() < 1 || v.get<long long>() > INT32_MAX) {
      return (error = "pid must be an integer in [1, 2147483647]", false);
    }
    reg.pid = static_cast<uint32_t>(v.get<long long>());
  }
  return true;
}

// An integer field in [lo, hi] of the request itself.
bool get_top_uint(const nlohmann::json& j, const char* key, long long lo, long long hi, uint32_t& out,
                  std::string& error) {
  if (!j.contains(key) || !j[key].is_number_integer()) return (error = std::string(key) + " must be an integer", false);
  const long long x = j[key].get<long long>();
  if (x < lo || x > hi) {
    error = std::string(key) + " = " + std::to_string(x) + " is outside [" + std::to_string(lo) + ", " +
            std::to_string(hi) + "]";
    return false;
  }
  out = static_cast<uint32_t>(x);
  return true;
}

}  // namespace

const char* to_string(ControlOp op) {
  switch (op) {
    case ControlOp::kStatus: return "status";
    case ControlOp::kReset: return "reset";
    case ControlOp::kSave: return "save";
    case ControlOp::kStop: return "stop";
    case ControlOp::kSetForceParams: return "set_force_params";
    case ControlOp::kRegisterSet: return "register_set";
    case ControlOp::kUnregisterSet: return "unregister_set";
  }
  return "unknown";
}

DecodeControlResult decode_control_request(std::span<const std::byte> message) {
  if (message.empty()) return fail("empty request");
  if (message.size() > kMaxControlRequestBytes) {
    return fail("request of " + std::to_string(message.size()) + " bytes exceeds " +
                std::to_string(kMaxControlRequestBytes));
  }
  const std::string_view text(reinterpret_cast<const char*>(message.data()), message.size());
  if (nesting_depth(text) > kMaxControlNesting) {
    return fail("request nests deeper than " + std::to_string(kMaxControlNesting) + " levels");
  }
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return fail("request is not valid JSON");
  if (!j.is_object()) return fail("request must be a JSON object");
  if (!j.contains("v") || !j["v"].is_number_integer() || j["v"].get<long long>() != kControlVersion) {
    return fail("field v must be the integer " + std::to_string(kControlVersion));
  }
  if (!j.contains("op") || !j["op"].is_string()) return fail("field op must be a string");
  const std::string op = j["op"].get<std::string>();
  ControlRequest r;
  std::vector<std::string_view> allowed{"v", "op"};
  if (op == "status") {
    r.op = ControlOp::kStatus;
  } else if (op == "reset") {
    r.op = ControlOp::kReset;
  } else if (op == "stop") {
    r.op = ControlOp::kStop;
  } else if (op == "save") {
    r.op = ControlOp::kSave;
    allowed.push_back("dir");
    if (!j.contains("dir") || !j["dir"].is_string()) return fail("save needs a string field dir");
    r.save_dir = j["dir"].get<std::string>();
    if (r.save_dir.empty() || r.save_dir.size() > kMaxControlPathBytes || r.save_dir.find('\0') != std::string::npos) {
      return fail("dir must be a non-empty path of at most " + std::to_string(kMaxControlPathBytes) +
                  " bytes without NUL");
    }
  } else if (op == "set_force_params") {
    r.op = ControlOp::kSetForceParams;
    allowed.push_back("params");
    if (!j.contains("params") || !j["params"].is_object()) return fail("set_force_params needs an object params");
    const nlohmann::json& p = j["params"];
    std::string error;
    for (const auto& [key, value] : p.items()) {
      bool ok = true;
      if (key == "n") {
        ok = get_int(p, "n", 3, 15, r.params.n, error) &&
             (*r.params.n % 2 == 1 || (error = "params.n must be odd", false));
      } else if (key == "step") {
        ok = get_int(p, "step", 1, 64, r.params.step, error);
      } else if (key == "sigma_samples") {
        ok = get_number(p, "sigma_samples", 0.0, 15.0, true, r.params.sigma_samples, error);
      } else if (key == "min_observed_fraction") {
        ok = get_number(p, "min_observed_fraction", 0.0, 1.0, true, r.params.min_observed_fraction, error);
      } else if (key == "f_max") {
        ok = get_number(p, "f_max", 0.0, 1e6, true, r.params.f_max, error);
      } else {
        return fail("unknown field params." + key + " (n, step, sigma_samples, min_observed_fraction, f_max)");
      }
      if (!ok) return fail(error);
    }
    if (p.empty()) return fail("params is empty");
  } else if (op == "register_set") {
    r.op = ControlOp::kRegisterSet;
    allowed.insert(allowed.end(), {"name", "points_L", "T_L_R", "pid"});
    std::string error;
    if (!decode_registration(j, r, error)) return fail(error);
  } else if (op == "unregister_set") {
    r.op = ControlOp::kUnregisterSet;
    allowed.insert(allowed.end(), {"set", "generation"});
    std::string error;
    // The slot bound is the segment's (the service checks it against max_sets); 2^16 bounds it here.
    if (!get_top_uint(j, "set", 0, 65535, r.set, error) ||
        !get_top_uint(j, "generation", 1, UINT32_MAX, r.generation, error)) {
      return fail(error);
    }
  } else {
    return fail("unknown op '" + op.substr(0, 64) +
                "' (status, reset, save, stop, set_force_params, register_set, unregister_set)");
  }
  for (const auto& [key, value] : j.items()) {
    bool known = false;
    for (const std::string_view a : allowed) known = known || key == a;
    if (!known) return fail("unknown field '" + key.substr(0, 64) + "' for op " + op);
  }
  DecodeControlResult out;
  out.request = std::move(r);
  return out;
}

}  // namespace forcefield::protocol
