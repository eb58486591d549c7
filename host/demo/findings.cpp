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

const SchemeOutcome* twin_of(const DemoResult& r) {
  for (const auto& s : r.schemes) {
    if (s.spec.noise_free) return &s;
  }
  return nullptr;
}

bool has_force(const ForceResult& f) { return (f.status & force_status::kOk) && f.force_W.norm() > 0; }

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

namespace {

/// "m [lo, hi]" with `decimals` places and a scale.
std::string iv(const Interval& i, int decimals, double scale = 1.0) {
  if (i.n < 2) return num(scale * i.mean, decimals) + " [n/a]";
  return num(scale * i.mean, decimals) + " [" + num(scale * i.low, decimals) + ", " + num(scale * i.high, decimals) +
         "]";
}

/// The verdict of "`who` is the best by metric" from the paired intervals against every rival:
/// each difference (who − rival, sign-adjusted so that > 0 favours `who`) and, when `who` is not the
/// best, the best's. `better_higher`: larger is better.
struct Ranked {
  std::string verdict;
  std::string text;
};

Ranked rank_claim(const std::vector<const SchemeStudy*>& schemes, const std::string& who,
                  const std::function<double(const SchemeStudy&)>& value,
                  const std::function<Interval(const SchemeStudy&, const SchemeStudy&)>& paired, bool better_higher,
                  int decimals, double scale, const char* unit) {
  Ranked out;
  const SchemeStudy* claimed = nullptr;
  const SchemeStudy* best = nullptr;
  for (const auto* s : schemes) {
    if (s->name == who) claimed = s;
    const double v = value(*s);
    if (!std::isfinite(v)) continue;
    if (!best || (better_higher ? v > value(*best) : v < value(*best))) best = s;
  }
  if (!claimed || !best) {
    out.verdict = kNotDecidable;
    out.text = "no data.";
    return out;
  }
  std::vector<std::pair<double, const SchemeStudy*>> order;
  for (const auto* s : schemes) order.emplace_back(value(*s), s);
  std::stable_sort(order.begin(), order.end(), [&](const auto& a, const auto& b) {
    if (!std::isfinite(a.first)) return false;
    if (!std::isfinite(b.first)) return true;
    return better_higher ? a.first > b.first : a.first < b.first;
  });
  out.text = std::string("ranking (") + unit + ", best first): ";
  for (size_t i = 0; i < order.size(); ++i) {
    out.text += (i ? ", " : "") + order[i].second->name + " " + num(scale * order[i].first, decimals);
  }
  const double sign = better_higher ? 1.0 : -1.0;
  auto favour = [&](const SchemeStudy& a, const SchemeStudy& b) {  // a − b, > 0 favours a
    Interval d = paired(a, b);
    d.mean *= sign;
    const double lo = d.low * sign, hi = d.high * sign;
    d.low = std::min(lo, hi);
    d.high = std::max(lo, hi);
    return d;
  };
  if (best == claimed) {
    bool separated = true;
    std::string closest;
    double closest_low = std::numeric_limits<double>::infinity();
    for (const auto* s : schemes) {
      if (s == claimed) continue;
      const Interval d = favour(*claimed, *s);
      if (!(d.n >= 2 && d.low > 0)) separated = false;
      if (d.n >= 2 && d.low < closest_low) {
        closest_low = d.low;
        closest = s->name + " by " + iv(d, decimals + 1, scale);
      }
    }
    out.verdict = separated ? kReproduced : kNotDecidable;
    out.text += ". " + who + " is first; its closest rival: " + closest +
                (separated ? " (every paired interval excludes 0)." : " (an interval includes 0: not separated).");
  } else {
    const Interval d = favour(*best, *claimed);
    const bool significant = d.n >= 2 && d.low > 0;
    out.verdict = significant ? kNotReproduced : kNotDecidable;
    out.text += ". " + best->name + " is first, ahead of " + who + " by " + iv(d, decimals + 1, scale) +
                (significant ? " (the interval excludes 0)." : " (the interval includes 0: not separated).");
  }
  return out;
}

}  // namespace

std::vector<Finding> compare_with_paper(const DemoResult& r) {
  std::vector<Finding> out;
  const StudyResult& st = r.study;
  std::vector<const SchemeStudy*> schemes;
  for (const auto& s : st.schemes) schemes.push_back(&s);
  const SchemeStudy* minimum = find_study_scheme(st, "minimum");
  const SchemeStudy* exp3 = find_study_scheme(st, "exp n=3");
  if (schemes.empty() || !minimum || !exp3 || st.seeds < 1) return out;
  const int P = valid_point_count(st);
  const std::string units = format("%d valid points x %d seeds", P, st.seeds);
  const std::pair<Metric, const char*> cos_refs[] = {{Metric::kCosAnalytic, "analytic scene"},
                                                     {Metric::kCosTwin, "twin"}};
  const Metric absnorm[] = {Metric::kAbsNormDiffAnalytic, Metric::kAbsNormDiffTwin};
  const Metric norm[] = {Metric::kNormDiffAnalytic, Metric::kNormDiffTwin};

  // 1. exp n = 3 best on average: the mean cosine over positions.
  for (int k = 0; k < 2; ++k) {
    const Metric m = cos_refs[k].first;
    Finding f;
    f.claim = "exp merging with n = 3 performs best on average (mean cosine of the force direction)";
    f.reference = cos_refs[k].second;
    const Ranked over_p = rank_claim(
        schemes, "exp n=3", [&](const SchemeStudy& s) { return over_points(st, s, m).mean; },
        [&](const SchemeStudy& a, const SchemeStudy& b) { return paired_over_points(st, a, b, m); }, true, 4, 1.0,
        "mean cosine over positions");
    const Ranked over_k = rank_claim(
        schemes, "exp n=3", [&](const SchemeStudy& s) { return over_seeds(st, s, m).mean; },
        [&](const SchemeStudy& a, const SchemeStudy& b) { return paired_over_seeds(st, a, b, m); }, true, 4, 1.0,
        "the same, interval over seeds");
    f.verdict = over_p.verdict;
    f.evidence = "Over positions (" + units + "), " + over_p.text + " Over seeds (noise only): " + over_k.verdict +
                 "; " + over_k.text;
    out.push_back(f);
  }
  // 2. Minimum merging is the most sensitive to noise.
  {
    Finding f;
    f.claim = "minimum merging is the most sensitive to noise";
    if (!r.noisy) {
      f.verdict = kNotDecidable;
      f.evidence = "The run used noise-free depth.";
    } else {
      const Ranked tsdf = rank_claim(
          schemes, "minimum", [&](const SchemeStudy& s) { return mean_interval(s.noise_sensitivity_m).mean; },
          [&](const SchemeStudy& a, const SchemeStudy& b) {
            return paired_seed_values(a.noise_sensitivity_m, b.noise_sensitivity_m);
          },
          true, 3, 1e3, "TSDF noise sensitivity [mm], largest first; interval over seeds");
      const Ranked force = rank_claim(
          schemes, "minimum", [&](const SchemeStudy& s) { return over_points(st, s, Metric::kCosOwnNoiseFree).mean; },
          [&](const SchemeStudy& a, const SchemeStudy& b) {
            return paired_over_points(st, a, b, Metric::kCosOwnNoiseFree);
          },
          false, 4, 1.0, "cosine between the force with and without noise, lowest first; interval over positions");
      if (tsdf.verdict == kReproduced && force.verdict == kReproduced) {
        f.verdict = kReproduced;
      } else if (tsdf.verdict == kNotReproduced || force.verdict == kNotReproduced) {
        f.verdict = kNotReproduced;
      } else {
        f.verdict = kNotDecidable;
      }
      f.evidence = "(a) TSDF: mean |TSDF with noise - the same scheme without noise| over the detail box's band: " +
                   tsdf.verdict + "; " + tsdf.text + " (b) Forces: " + force.verdict + "; " + force.text +
                   " Reproduced needs both.";
    }
    out.push_back(f);
  }
  // 3. Minimum merging places position 4 inside the object.
  {
    Finding f;
    f.claim = "minimum merging wrongly places position 4 (near the top rim) inside the object";
    size_t p4 = 0;
    for (size_t p = 0; p < st.points.size(); ++p) {
      if (st.points[p].label == "P4") p4 = p;
    }
    auto inside_count = [&](const SchemeStudy& s) {
      int n = 0;
      for (int k = 0; k < st.seeds; ++k) n += (s.status[p4][size_t(k)] & force_status::kInsideObject) != 0;
      return n;
    };
    const int n = inside_count(*minimum), K = st.seeds;
    // Wilson score interval of the proportion (95 %).
    const double z = 1.959964, ph = double(n) / K;
    const double centre = (ph + z * z / (2 * K)) / (1 + z * z / K);
    const double half = z * std::sqrt(ph * (1 - ph) / K + z * z / (4.0 * K * K)) / (1 + z * z / K);
    f.verdict = centre - half > 0.5 ? kReproduced : (centre + half < 0.5 ? kNotReproduced : kNotDecidable);
    std::string others;
    for (const auto* s : schemes) {
      if (s != minimum && inside_count(*s) > 0) {
        others += (others.empty() ? "" : ", ") + s->name + format(" %d of %d", inside_count(*s), K);
      }
    }
    f.evidence =
        format(
            "Minimum's status is inside at P4 in %d of %d seeds (proportion %.2f, Wilson 95 %% "
            "interval [%.2f, %.2f]; reproduced when it lies above 0.5). ",
            n, K, ph, centre - half, centre + half) +
        (others.empty() ? "No other scheme is inside there in any seed." : "Others inside there: " + others + ".") +
        (st.validity[p4].valid ? "" : " P4 fails the band-validity check (see the table of points).");
    out.push_back(f);
  }
  // 4. All schemes underestimate the proximity (weaker forces than the reference).
  for (int k = 0; k < 2; ++k) {
    Finding f;
    f.claim = "all merging schemes underestimate the proximity of the obstacle (a weaker force than the reference)";
    f.reference = cos_refs[k].second;
    int below = 0, above = 0;
    std::string text;
    for (const auto* s : schemes) {
      const Interval i = over_points(st, *s, norm[k]);
      below += i.n >= 2 && i.high < 0;
      above += i.n >= 2 && i.low > 0;
      text += (text.empty() ? "" : ", ") + s->name + " " + iv(i, 2);
    }
    const int S = static_cast<int>(schemes.size());
    f.verdict = below == S ? kReproduced : (above > 0 ? kNotReproduced : kNotDecidable);
    f.evidence = format("Mean ||F|| - ||F_ref|| over positions [1/m] (%s): ", units.c_str()) + text +
                 format(". %d of %d schemes are significantly weaker, %d significantly stronger.", below, S, above);
    if (k == 0) {
      f.implied = true;
      // The noise-free twin shows the projective bias alone.
      std::vector<double> twin_diff;
      for (size_t p = 0; p < st.points.size(); ++p) {
        if (!st.validity[p].valid) continue;
        const ForceResult& t = st.twin_forces[p];
        twin_diff.push_back(((t.status & force_status::kOk) ? t.force_W.norm() : 0.0) -
                            st.points[p].analytic_force_W.norm());
      }
      f.evidence +=
          " Implied in advance for a noise-free reconstruction: a projective distance is never smaller than the "
          "Euclidean one (the ray meets the surface no nearer than the closest point), so d reads too large and the "
          "force too weak whatever the merging; the noise-free twin here: " +
          iv(mean_interval(twin_diff), 2) +
          " 1/m. What noise adds is not implied: minimum merging keeps the nearest noisy observation, which can "
          "overshoot towards the surface.";
    }
    out.push_back(f);
  }
  // 5. Minimum has the smallest norm difference.
  for (int k = 0; k < 2; ++k) {
    const Metric m = absnorm[k];
    Finding f;
    f.claim = "minimum merging has the smallest norm difference (estimates the proximity best)";
    f.reference = cos_refs[k].second;
    const Ranked rk = rank_claim(
        schemes, "minimum", [&](const SchemeStudy& s) { return over_points(st, s, m).mean; },
        [&](const SchemeStudy& a, const SchemeStudy& b) { return paired_over_points(st, a, b, m); }, false, 2, 1.0,
        "mean |norm difference| over positions [1/m], smallest first");
    f.verdict = rk.verdict;
    f.evidence = rk.text;
    if (k == 0) {
      f.implied = true;
      f.evidence +=
          " Implied in advance: every scheme overestimates d (finding 4's reason), and minimum keeps the smallest "
          "|f| observed, so it is the least biased against the Euclidean distance by construction.";
    }
    out.push_back(f);
  }
  // 6. Fig. 2: minimum merging most closely approximates the ideal TSDF.
  for (int k = 0; k < 2; ++k) {
    Finding f;
    f.claim = "minimum merging most closely approximates the ideal TSDF (Fig. 2)";
    f.reference = cos_refs[k].second;
    auto values = [k](const SchemeStudy& s) -> const std::vector<double>& {
      return k == 0 ? s.mae_analytic_m : s.mae_twin_m;
    };
    const Ranked rk = rank_claim(
        schemes, "minimum", [&](const SchemeStudy& s) { return mean_interval(values(s)).mean; },
        [&](const SchemeStudy& a, const SchemeStudy& b) { return paired_seed_values(values(a), values(b)); }, false, 3,
        1e3,
        k == 0 ? "MAE against the analytic distance over the box's band [mm], smallest first; interval over seeds"
               : "mean |tsdf - twin| over the box's band [mm], smallest first; interval over seeds");
    f.verdict = rk.verdict;
    f.evidence = rk.text;
    if (k == 0) {
      f.implied = true;
      f.evidence +=
          " Implied in advance: the smallest of several projective distances is the closest to the Euclidean one "
          "when the noise is small against the projective bias (Oleynikova et al.'s argument).";
    }
    out.push_back(f);
  }
  // 7. Fig. 2: higher n brings exp merging closer to minimum merging.
  {
    Finding f;
    f.claim = "higher n brings exp merging closer to minimum merging (Fig. 2)";
    f.implied = true;
    std::string text;
    bool all_falling = true, any_rising = false;
    const SchemeStudy* previous = nullptr;
    for (const char* name : {"average", "exp n=1", "exp n=2", "exp n=3", "exp n=4", "exp n=5"}) {
      const SchemeStudy* s = find_study_scheme(st, name);
      if (!s) continue;
      text += (text.empty() ? "" : ", ") + std::string(name) + " " + iv(mean_interval(s->mae_minimum_m), 3, 1e3);
      if (previous) {
        const Interval d = paired_seed_values(s->mae_minimum_m, previous->mae_minimum_m);
        all_falling = all_falling && d.n >= 2 && d.high < 0;
        any_rising = any_rising || (d.n >= 2 && d.low > 0);
      }
      previous = s;
    }
    f.verdict = all_falling ? kReproduced : (any_rising ? kNotReproduced : kNotDecidable);
    f.evidence = "Mean |tsdf - tsdf_minimum| of the same seed over the box's band [mm], interval over seeds: " + text +
                 ". Reproduced when every step of n lowers it significantly (paired over seeds). Implied in "
                 "advance: eq. 5 weighs an observation by exp(-n|f|/mu), so as n grows the observation with the "
                 "smallest |f| dominates the mean, which is minimum merging's rule.";
    out.push_back(f);
  }
  return out;
}

}  // namespace forcefield::demo
