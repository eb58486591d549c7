// The findings of findings.h: the references, the means over positions and the verdicts (the
// rules: docs/validation.md).
#include "demo/findings.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "demo/text.h"

namespace forcefield::demo {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const SchemeOutcome* find_scheme(const DemoResult& r, const std::string& name) {
  for (const auto& s : r.schemes) {
    if (s.spec.name == name) return &s;
  }
  return nullptr;
}

const SchemeOutcome* twin_of(const DemoResult& r) {
  for (const auto& s : r.schemes) {
    if (s.spec.noise_free) return &s;
  }
  return nullptr;
}

bool has_force(const ForceResult& f) { return (f.status & force_status::kOk) && f.force_W.norm() > 0; }

/// "agrees" when both references give the same verdict, else both named.
std::string combine_verdicts(const std::string& vs_analytic, const std::string& vs_twin) {
  if (vs_analytic == vs_twin) return vs_analytic;
  return vs_analytic + " against the analytic scene, " + vs_twin + " against the twin";
}

std::vector<const SchemeOutcome*> noisy_schemes(const DemoResult& r) {
  std::vector<const SchemeOutcome*> out;
  for (const auto& s : r.schemes) {
    if (!s.spec.noise_free) out.push_back(&s);
  }
  return out;
}

/// Schemes sorted by key, best first (higher_is_better picks the order); NaN keys last.
std::vector<const SchemeOutcome*> ranked(std::vector<const SchemeOutcome*> schemes,
                                         const std::function<double(const SchemeOutcome&)>& key,
                                         bool higher_is_better) {
  std::stable_sort(schemes.begin(), schemes.end(), [&](const SchemeOutcome* a, const SchemeOutcome* b) {
    const double ka = key(*a), kb = key(*b);
    if (!std::isfinite(ka)) return false;
    if (!std::isfinite(kb)) return true;
    return higher_is_better ? ka > kb : ka < kb;
  });
  return schemes;
}

int rank_of(const std::vector<const SchemeOutcome*>& order, const std::string& name) {
  for (size_t i = 0; i < order.size(); ++i) {
    if (order[i]->spec.name == name) return static_cast<int>(i) + 1;
  }
  return 0;
}

std::string ranking_text(const std::vector<const SchemeOutcome*>& order,
                         const std::function<double(const SchemeOutcome&)>& key, int decimals, double scale = 1.0) {
  std::string out;
  for (const auto* s : order) {
    if (!out.empty()) out += ", ";
    out += s->spec.name + " " + num(scale * key(*s), decimals);
  }
  return out;
}

}  // namespace

/// The reference force at position p for scheme s; nullopt when the reference has no force there.
std::optional<Eigen::Vector3d> reference_force(const DemoResult& r, const SchemeOutcome& s, size_t p, Reference ref) {
  switch (ref) {
    case Reference::kTwin: {
      const SchemeOutcome* twin = twin_of(r);
      if (!twin || !has_force(twin->points[p].force)) return std::nullopt;
      return twin->points[p].force.force_W;
    }
    case Reference::kAnalytic:
      if (!(r.analytic_force_W[p].norm() > 0)) return std::nullopt;
      return r.analytic_force_W[p];
    case Reference::kOwnNoiseFree:
      if (p >= s.noise_free_forces.size() || !has_force(s.noise_free_forces[p])) return std::nullopt;
      return s.noise_free_forces[p].force_W;
  }
  return std::nullopt;
}

Means means(const DemoResult& r, const SchemeOutcome& s, Reference ref) {
  double c = 0, d = 0;
  int n = 0;
  for (size_t p = 0; p < s.points.size(); ++p) {
    const auto f_ref = reference_force(r, s, p, ref);
    if (!f_ref) continue;
    const ForceComparison cmp = compare_forces(s.points[p].force.force_W, *f_ref);
    c += std::isfinite(cmp.cosine) ? cmp.cosine : 0.0;
    d += std::abs(cmp.norm_diff);
    ++n;
  }
  Means m;
  m.positions = n;
  if (n > 0) {
    m.cosine = c / n;
    m.abs_norm_diff = d / n;
  }
  return m;
}

std::vector<Finding> compare_with_paper(const DemoResult& r) {
  std::vector<Finding> out;
  const auto schemes = noisy_schemes(r);
  const SchemeOutcome* twin = twin_of(r);
  const SchemeOutcome* minimum = find_scheme(r, "minimum");
  const SchemeOutcome* exp3 = find_scheme(r, "exp n=3");
  if (schemes.empty() || !twin || !minimum || !exp3 || r.points.size() < 4) return out;
  const std::pair<Reference, const char*> references[] = {{Reference::kAnalytic, "the analytic scene"},
                                                          {Reference::kTwin, "the twin"}};

  // 1. exp n = 3 best on average (Fig. 3c/d).
  {
    Finding f;
    f.claim = "exp merging with n = 3 performs best on average";
    std::string verdicts[2];
    for (int k = 0; k < 2; ++k) {
      const Reference ref = references[k].first;
      auto cos_key = [&](const SchemeOutcome& s) { return means(r, s, ref).cosine; };
      auto norm_key = [&](const SchemeOutcome& s) { return means(r, s, ref).abs_norm_diff; };
      const auto by_cos = ranked(schemes, cos_key, true);
      const auto by_norm = ranked(schemes, norm_key, false);
      const int rc = rank_of(by_cos, "exp n=3"), rn = rank_of(by_norm, "exp n=3");
      verdicts[k] = rc == 1 ? "agrees" : (rn == 1 ? "partly agrees" : "disagrees");
      f.evidence +=
          format("Against %s (over the %d positions where it has a force), mean cosine: exp n=3 ranks %d of %zu (",
                 references[k].second, means(r, *exp3, ref).positions, rc, schemes.size()) +
          ranking_text(by_cos, cos_key, 4) + "); mean |norm difference| [1/m]: exp n=3 ranks " + std::to_string(rn) +
          " (" + ranking_text(by_norm, norm_key, 2) + "). ";
    }
    f.verdict = combine_verdicts(verdicts[0], verdicts[1]);
    out.push_back(f);
  }
  // 2. Minimum merging is the most sensitive to noise (Fig. 2's spikes, the low cosine at position 1).
  {
    Finding f;
    f.claim = "minimum merging is the most sensitive to noise";
    if (!r.noisy) {
      f.verdict = "not tested";
      f.evidence = "The run used noise-free depth.";
    } else {
      auto ns_key = [](const SchemeOutcome& s) { return s.noise_sensitivity_m; };
      const auto by_ns = ranked(schemes, ns_key, false);  // least sensitive first
      const bool most = by_ns.back()->spec.name == "minimum";
      // Position 1 (the flat table), the noisy force against the same scheme without noise.
      auto own1_key = [&](const SchemeOutcome& s) {
        const auto ref = reference_force(r, s, 0, Reference::kOwnNoiseFree);
        if (!ref) return kNaN;
        const double c = compare_forces(s.points[0].force.force_W, *ref).cosine;
        return std::isfinite(c) ? c : 0.0;
      };
      const auto by_own1 = ranked(schemes, own1_key, true);
      const bool lowest_at_1 = by_own1.back()->spec.name == "minimum";
      auto twin1_key = [](const SchemeOutcome& s) {
        const double c = s.points[0].vs_twin.cosine;
        return std::isfinite(c) ? c : 0.0;
      };
      const auto by_twin1 = ranked(schemes, twin1_key, true);
      auto own_key = [&](const SchemeOutcome& s) { return means(r, s, Reference::kOwnNoiseFree).cosine; };
      const auto by_own = ranked(schemes, own_key, true);
      f.verdict = most && lowest_at_1 ? "agrees" : (most || lowest_at_1 ? "partly agrees" : "disagrees");
      f.evidence =
          "TSDF noise sensitivity (mean |TSDF with noise - TSDF without noise| of the same scheme over the "
          "band voxels of the box around the cylinder) [mm], least first: " +
          ranking_text(by_ns, ns_key, 3, 1e3) +
          (most ? " - minimum is the largest. " : " - minimum is not the largest. ") +
          "Force at position 1 (the table) with noise against the same scheme without noise, cosine, best first: " +
          ranking_text(by_own1, own1_key, 4) +
          (lowest_at_1 ? " - minimum is the lowest. " : " - minimum is not the lowest. ") +
          "The paper's measure, the cosine against the twin at position 1: " + ranking_text(by_twin1, twin1_key, 4) +
          " (this mixes the scheme's own bias with noise: the twin averages). Not part of the verdict: the mean "
          "over all four positions of the cosine between each scheme's forces with and without noise, best first: " +
          ranking_text(by_own, own_key, 4) + ".";
    }
    out.push_back(f);
  }
  // 3. Minimum merging believes position 4 is inside the cylinder.
  {
    const ForceResult& m4 = minimum->points[3].force;
    const bool inside = m4.status & force_status::kInsideObject;
    std::string others;
    for (const auto* s : schemes) {
      if (s != minimum && (s->points[3].force.status & force_status::kInsideObject)) {
        others += (others.empty() ? "" : ", ") + s->spec.name;
      }
    }
    Finding f;
    f.claim = "minimum merging wrongly places position 4 (near the top rim) inside the object";
    f.verdict = inside ? "agrees" : "disagrees";
    f.evidence =
        format(
            "Minimum at position 4: status %s, d = %.1f mm (true %.1f mm), cosine %s against the analytic "
            "force and %s against the twin's. ",
            status_text(m4).c_str(), 1e3 * m4.distance_m, 1e3 * r.true_distance_m[3],
            num(minimum->points[3].vs_analytic.cosine, 3).c_str(), num(minimum->points[3].vs_twin.cosine, 3).c_str()) +
        (others.empty() ? "No other scheme is inside there." : "Also inside there: " + others + ".");
    if (minimum->noise_free_forces.size() > 3) {
      const ForceResult& c4 = minimum->noise_free_forces[3];
      f.evidence +=
          format(" Minimum on noise-free depth: status %s, d = %.1f mm.", status_text(c4).c_str(), 1e3 * c4.distance_m);
    }
    out.push_back(f);
  }
  // 4. All schemes underestimate the proximity: weaker forces than the reference's.
  {
    Finding f;
    f.claim = "all merging schemes underestimate the proximity of the obstacle (a weaker force than the reference)";
    std::string verdicts[2];
    for (int k = 0; k < 2; ++k) {
      int weaker = 0, total = 0;
      for (const auto* s : schemes) {
        for (size_t p = 0; p < s->points.size(); ++p) {
          const auto ref = reference_force(r, *s, p, references[k].first);
          if (!ref) continue;
          ++total;
          weaker += s->points[p].force.force_W.norm() < ref->norm();
        }
      }
      verdicts[k] = total > 0 && weaker == total ? "agrees" : (2 * weaker > total ? "partly agrees" : "disagrees");
      f.evidence += format("Against %s: %d of %d (scheme, position) pairs have the weaker force. ",
                           references[k].second, weaker, total);
    }
    f.verdict = combine_verdicts(verdicts[0], verdicts[1]);
    out.push_back(f);
  }
  // 5. Minimum merging estimates the proximity marginally better (the smallest norm difference).
  {
    Finding f;
    f.claim = "minimum merging has the smallest norm difference";
    std::string verdicts[2];
    for (int k = 0; k < 2; ++k) {
      const Reference ref = references[k].first;
      auto norm_key = [&](const SchemeOutcome& s) { return means(r, s, ref).abs_norm_diff; };
      const auto by_norm = ranked(schemes, norm_key, false);
      verdicts[k] = by_norm.front()->spec.name == "minimum" ? "agrees" : "disagrees";
      f.evidence += std::string("Mean |norm difference| against ") + references[k].second +
                    " [1/m], smallest first: " + ranking_text(by_norm, norm_key, 2) + ". ";
    }
    f.verdict = combine_verdicts(verdicts[0], verdicts[1]);
    out.push_back(f);
  }
  // 6. Fig. 2: minimum merging most closely approximates the ideal TSDF.
  {
    Finding f;
    f.claim = "minimum merging most closely approximates the ideal TSDF (Fig. 2)";
    auto mae_key = [](const SchemeOutcome& s) { return s.mae_band_m; };
    auto twin_key = [](const SchemeOutcome& s) { return s.mae_vs_twin_m; };
    const auto by_mae = ranked(schemes, mae_key, false);
    const auto by_twin = ranked(schemes, twin_key, false);
    f.verdict = combine_verdicts(by_mae.front()->spec.name == "minimum" ? "agrees" : "disagrees",
                                 by_twin.front()->spec.name == "minimum" ? "agrees" : "disagrees");
    f.evidence = "MAE against the analytic distance over the band [mm], smallest first: " +
                 ranking_text(by_mae, mae_key, 2, 1e3) +
                 ". Mean |tsdf - twin| [mm]: " + ranking_text(by_twin, twin_key, 2, 1e3) + ".";
    out.push_back(f);
  }
  // 7. Fig. 2: higher n brings exp merging closer to minimum merging.
  {
    Finding f;
    f.claim = "higher n brings exp merging closer to minimum merging (Fig. 2)";
    std::vector<double> d;
    std::string text;
    for (const char* name : {"average", "exp n=1", "exp n=2", "exp n=3", "exp n=4", "exp n=5"}) {
      const SchemeOutcome* s = find_scheme(r, name);
      if (!s) continue;
      d.push_back(s->mae_vs_minimum_m);
      text += (text.empty() ? "" : ", ") + std::string(name) + " " + num(1e3 * s->mae_vs_minimum_m, 2);
    }
    bool decreasing = d.size() >= 2;
    for (size_t i = 1; i < d.size(); ++i) decreasing = decreasing && d[i] < d[i - 1];
    f.verdict = decreasing ? "agrees" : "disagrees";
    f.evidence =
        "Mean |tsdf - tsdf_minimum| over band voxels observed in both [mm] (average is exp with n -> 0): " + text +
        (decreasing ? " - falling with n." : " - not falling with n throughout.");
    out.push_back(f);
  }
  return out;
}

}  // namespace forcefield::demo
