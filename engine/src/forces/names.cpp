// Names of the force pass's status bits and options (for CSV output and the command line).
#include <string>

#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {

std::string force_status::names(uint32_t status) {
  static constexpr std::pair<uint32_t, const char*> kNames[] = {
      {kOk, "ok"},
      {kOutsideVolume, "outside_volume"},
      {kInsufficientlyObserved, "insufficiently_observed"},
      {kInsideObject, "inside_object"},
      {kZeroGradient, "zero_gradient"},
      {kDistanceFallback, "distance_fallback"},
  };
  std::string out;
  for (const auto& [bit, name] : kNames) {
    if (!(status & bit)) continue;
    if (!out.empty()) out += '|';
    out += name;
  }
  return out.empty() ? "none" : out;
}

ForceClamp parse_force_clamp(std::string_view name) {
  if (name == "hard") return ForceClamp::kHard;
  if (name == "tanh") return ForceClamp::kTanh;
  throw Error(ErrorCode::kInvalidArgument, "unknown force clamp '" + std::string(name) + "' (expected hard or tanh)");
}

DistanceSampling parse_distance_sampling(std::string_view name) {
  if (name == "trilinear") return DistanceSampling::kTrilinear;
  if (name == "nearest") return DistanceSampling::kNearest;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown distance sampling '" + std::string(name) + "' (expected trilinear or nearest)");
}

FillRule parse_fill_rule(std::string_view name) {
  if (name == "nearest") return FillRule::kNearestSource;
  if (name == "arrival") return FillRule::kMinArrival;
  if (name == "plane") return FillRule::kPlaneFit;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown fill rule '" + std::string(name) + "' (expected nearest, arrival or plane)");
}

InsideForce parse_inside_force(std::string_view name) {
  if (name == "push-out") return InsideForce::kPushOut;
  if (name == "as-printed") return InsideForce::kAsPrinted;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown inside force '" + std::string(name) + "' (expected push-out or as-printed)");
}

WrenchMean parse_wrench_mean(std::string_view name) {
  if (name == "contributing") return WrenchMean::kContributing;
  if (name == "all") return WrenchMean::kAllPoints;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown wrench mean '" + std::string(name) + "' (expected contributing or all)");
}

}  // namespace forcefield
