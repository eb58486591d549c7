#pragma once
// Comparing a force result with CpuForceQuery, the literal reference (forcefield/cpu_force_query.h),
// when both run in double precision: the optimised evaluator (compute_forces_cpu) and the host path
// (compute_forces_from_slabs, ForceQuery's kHost) compute the same formulas with the sums in
// another order, so they agree to rounding. The GPU (float) has its own, looser tolerances in
// tests/engine/test_force_query.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include <Eigen/Core>

#include "forcefield/force.h"

namespace forcefield::parity {

inline constexpr double kLiteralDistanceToleranceM = 1e-12;    // |Δd|, metres
inline constexpr double kLiteralGradientTolerance = 1e-11;     // ‖Δ∇C‖, m/m (‖∇C‖ ≈ 1)
inline constexpr double kLiteralPlaneFitTolerance = 1e-9;      // ‖Δ∇C‖, m/m: a 4×4 solve amplifies rounding
inline constexpr double kLiteralForceCosineTolerance = 1e-12;  // 1 − cos between the force directions
inline constexpr double kLiteralForceRelTolerance = 1e-9;      // |Δ|F|| / |F|

/// ∇C came from the plane fit's 4×4 solve (or, when the fit was singular, is exactly 0 on both
/// sides): the looser gradient tolerance applies.
inline bool through_plane_fit(const ForceResult& literal, const ForceParams& params) {
  return literal.filled != 0 && params.fill == FillRule::kPlaneFit;
}

/// `got` (double precision, any order of sums) against the literal reference: identical status
/// bits, fill flag and observed count; d, ∇C and F within the tolerances above; no force where the
/// reference has none. Returns false (after reporting) when the discrete fields differ.
inline bool expect_matches_literal(const ForceResult& got, const ForceResult& literal, const ForceParams& params,
                                   const std::string& where) {
  EXPECT_EQ(got.status, literal.status) << where << " |g| " << got.gradient_W.norm() << " vs "
                                        << literal.gradient_W.norm();
  EXPECT_EQ(got.filled, literal.filled) << where;
  EXPECT_EQ(got.observed_count, literal.observed_count) << where;
  if (got.status != literal.status || got.filled != literal.filled || got.observed_count != literal.observed_count) {
    return false;
  }
  EXPECT_NEAR(got.distance_m, literal.distance_m, kLiteralDistanceToleranceM) << where;
  const double g_tol = through_plane_fit(literal, params) ? kLiteralPlaneFitTolerance : kLiteralGradientTolerance;
  EXPECT_LE((got.gradient_W - literal.gradient_W).norm(), g_tol) << where;
  if (literal.status & force_status::kOk) {
    EXPECT_GE(got.force_W.normalized().dot(literal.force_W.normalized()), 1.0 - kLiteralForceCosineTolerance) << where;
    EXPECT_LE(std::abs(got.force_W.norm() - literal.force_W.norm()), kLiteralForceRelTolerance * literal.force_W.norm())
        << where;
  } else {
    EXPECT_EQ(got.force_W, Eigen::Vector3d::Zero()) << where;
  }
  return true;
}

}  // namespace forcefield::parity
