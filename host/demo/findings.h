#pragma once
// The demo's findings (internal to host/demo): every measure derived from a DemoResult after the
// experiment (means over positions against a reference force, the verdicts on the paper's claims),
// computed here only; the writers (report.h) and `forcefield demo`'s summary print them.
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "demo/experiment.h"

namespace forcefield::demo {

/// The reference a force is compared with.
enum class Reference {
  kTwin,          // the twin: average merging on noise-free depth (the paper's simulation)
  kAnalytic,      // Ψ(1/d_true)·∇sdf
  kOwnNoiseFree,  // the same scheme on noise-free depth (the detail box)
};

/// The reference force at position p for scheme s; nullopt when the reference has no force there.
std::optional<Eigen::Vector3d> reference_force(const DemoResult& r, const SchemeOutcome& s, size_t p, Reference ref);

/// Mean over the positions where the reference has a force: cosine (a missing force scores 0) and
/// |‖F‖ − ‖F_ref‖|.
struct Means {
  double cosine = std::numeric_limits<double>::quiet_NaN();
  double abs_norm_diff = std::numeric_limits<double>::quiet_NaN();
  int positions = 0;
};

Means means(const DemoResult& r, const SchemeOutcome& s, Reference ref);

/// One of the paper's findings (§IV-A) checked against our numbers.
struct Finding {
  std::string claim;     // the paper's statement
  std::string verdict;   // "agrees", "partly agrees", "disagrees" or "not tested"
  std::string evidence;  // the numbers behind the verdict, one or more sentences
};

/// The paper's findings, judged from `result` (the rules are in docs/validation.md): the three of
/// §IV-A (exp n = 3 best on average; minimum merging most sensitive to noise; minimum merging
/// wrongly inside at position 4), its two side remarks (all schemes underestimate the proximity;
/// minimum has the smallest norm difference) and the two of Fig. 2 (minimum merging closest to the
/// ideal TSDF; higher n closer to minimum). Force findings are judged against both references.
std::vector<Finding> compare_with_paper(const DemoResult& result);

}  // namespace forcefield::demo
