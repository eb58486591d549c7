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

/// One of the paper's findings (§IV-A, Fig. 2) judged from the study (demo/study.h).
struct Finding {
  std::string claim;      // the paper's statement
  std::string reference;  // what it is judged against: "analytic scene", "twin" or "" (none needed)
  std::string verdict;    // "reproduced", "not reproduced" or "not decidable here"
  std::string evidence;   // the statistic behind the verdict, with its 95 % interval
  bool implied = false;   // the method decides it before any experiment (why: in `evidence`)
};

inline constexpr const char* kReproduced = "reproduced";
inline constexpr const char* kNotReproduced = "not reproduced";
inline constexpr const char* kNotDecidable = "not decidable here";

/// The paper's findings, each against the analytic scene and the twin where a reference matters,
/// judged from result.study by the rules of docs/validation.md ("Findings"): a ranking claim is
/// reproduced when the paired 95 % interval of the difference to every rival excludes zero in its
/// favour, not reproduced when a rival's interval excludes zero against it, and not decidable
/// otherwise. Findings the method implies in advance have `implied` set and are reported apart.
std::vector<Finding> compare_with_paper(const DemoResult& result);

}  // namespace forcefield::demo
