// ForceParams validation, the observed-cell threshold and Ψ (eq. 6), plus the checks of volume
// data and control points that every entry point (optimised or literal) runs first.

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "check.h"
#include "forcefield/force.h"

namespace forcefield {
namespace forces_detail {

void validate_volume(const VolumeConfig& config, const VolumeData& data) {
  validate(config);
  if (data.origin != std::array<int64_t, 3>{0, 0, 0} || data.dims != config.dims) {
    invalid("VolumeData must cover the whole volume (origin 0, dims = config.dims)");
  }
  const auto count = static_cast<size_t>(config.voxel_count());
  if (data.tsdf_m.size() != count || data.weight.size() != count) {
    invalid("VolumeData holds " + str(data.tsdf_m.size()) + " tsdf and " + str(data.weight.size()) +
            " weight values, the volume has " + str(count) + " voxels");
  }
}

void check_points(std::span<const Eigen::Vector3d> p_cp_W) {
  if (p_cp_W.size() > kMaxControlPoints) {
    invalid(str(p_cp_W.size()) + " control points exceed kMaxControlPoints = " + str(kMaxControlPoints));
  }
  for (size_t i = 0; i < p_cp_W.size(); ++i) {
    if (!p_cp_W[i].allFinite()) invalid("control point " + str(i) + " is not finite");
  }
}

}  // namespace forces_detail

using forces_detail::invalid;
using forces_detail::str;

void validate(const ForceParams& p) {
  if (p.n < 3 || p.n % 2 == 0 || p.n > kMaxNeighbourhoodSize) {
    invalid("ForceParams.n must be odd and in [3, " + str(kMaxNeighbourhoodSize) + "], got " + str(p.n));
  }
  if (p.step < 1) invalid("ForceParams.step must be >= 1, got " + str(p.step));
  if (!std::isfinite(p.sigma_samples) || p.sigma_samples <= 0) {
    invalid("ForceParams.sigma_samples must be finite and > 0, got " + str(p.sigma_samples));
  }
  if (!std::isfinite(p.min_observed_fraction) || p.min_observed_fraction <= 0 || p.min_observed_fraction > 1) {
    invalid("ForceParams.min_observed_fraction must be in (0, 1], got " + str(p.min_observed_fraction));
  }
  if (!std::isfinite(p.f_max) || p.f_max <= 0) {
    invalid("ForceParams.f_max must be finite and > 0, got " + str(p.f_max));
  }
  if (p.clamp != ForceClamp::kHard && p.clamp != ForceClamp::kTanh) {
    invalid("ForceParams.clamp: unknown value " + str(static_cast<uint32_t>(p.clamp)));
  }
  if (p.distance != DistanceSampling::kTrilinear && p.distance != DistanceSampling::kNearest) {
    invalid("ForceParams.distance: unknown value " + str(static_cast<uint32_t>(p.distance)));
  }
  if (p.fill != FillRule::kNearestSource && p.fill != FillRule::kMinArrival && p.fill != FillRule::kPlaneFit) {
    invalid("ForceParams.fill: unknown value " + str(static_cast<uint32_t>(p.fill)));
  }
  if (p.inside != InsideForce::kPushOut && p.inside != InsideForce::kAsPrinted) {
    invalid("ForceParams.inside: unknown value " + str(static_cast<uint32_t>(p.inside)));
  }
  if (p.wrench_mean != WrenchMean::kContributing && p.wrench_mean != WrenchMean::kAllPoints) {
    invalid("ForceParams.wrench_mean: unknown value " + str(static_cast<uint32_t>(p.wrench_mean)));
  }
}

ForceParams paper_literal(ForceParams p) {
  p.distance = DistanceSampling::kNearest;  // "the inverse of the current voxel's TSDF value"
  p.clamp = ForceClamp::kHard;              // Ψ: a clamp of the magnitude, min(1/d, F_max)
  p.truncated_as_unobserved = true;         // §III-A.3: truncated cells are not "observed points"
  p.fill = FillRule::kNearestSource;        // the wavefront: closest observed cell + its value
  p.inside = InsideForce::kAsPrinted;       // eq. 6 with the sign of d
  p.wrench_mean = WrenchMean::kAllPoints;   // eq. 16: 1/n_cp over every control point
  return p;
}

uint32_t min_observed_cells(const ForceParams& p) {
  validate(p);
  const double cells = double(p.n) * p.n * p.n;
  // The 1e-9 keeps v·n³ that is an integer up to rounding (v = 1/3, n = 3) at that integer.
  return static_cast<uint32_t>(std::ceil(p.min_observed_fraction * cells - 1e-9));
}

double clamp_force(double d_m, ForceClamp shape, double f_max) {
  if (!std::isfinite(f_max) || f_max <= 0) invalid("f_max must be finite and > 0, got " + str(f_max));
  // Both shapes return F_max for d ≤ 0 (at or inside a surface) and never divide by a d that
  // could overflow 1/d.
  switch (shape) {
    case ForceClamp::kHard: return d_m <= 1.0 / f_max ? f_max : 1.0 / d_m;
    case ForceClamp::kTanh:
      if (d_m <= 0.0) return f_max;
      // tanh(x) = 1 in double for x ≥ 20; the cap keeps x finite for tiny d.
      return f_max * std::tanh(std::min(1.0 / (d_m * f_max), 20.0));
  }
  invalid("unknown force clamp shape " + str(static_cast<uint32_t>(shape)));
}

}  // namespace forcefield
