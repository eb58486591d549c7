// The interleaved repeats (interleaved.h): every engine of a size, frame by frame in rotating
// order, R times.
#include "interleaved.h"

#include <algorithm>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "cases.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "timing.h"

namespace bench_fusion {
namespace {

double median_of(const std::vector<double>& v) { return summary(v)["median"].get<double>(); }

json spread(const std::vector<double>& v) {
  if (v.empty()) return nullptr;
  return {{"median", median_of(v)},
          {"min", *std::min_element(v.begin(), v.end())},
          {"max", *std::max_element(v.begin(), v.end())},
          {"per_repeat", v}};
}

// Whether the run's case (size n, scheme label) has `engine` verified.
bool verified_in(const json& cases, int64_t n, const std::string& label, const std::string& engine) {
  for (const auto& c : cases) {
    if (c["size"].get<int64_t>() != n || c["scheme"].get<std::string>() != label) continue;
    const json& e = c["engines"];
    return e.contains(engine) && e[engine].contains("verification") && e[engine]["verification"]["passed"].get<bool>();
  }
  return false;
}

// One participant: its name, how it fuses frame f, how it empties its volume, its GPU time.
struct Participant {
  std::string name;
  bool ours = false;
  std::function<void(size_t)> integrate;
  std::function<void()> reset;
  std::function<double()> gpu_ms;  // < 0: none
};

}  // namespace

json run_interleaved(ff::Engine& engine, const Options& o, const Workload& w, int64_t n, const json& cases,
                     std::vector<PeerSlot>& peers) {
  json out;
  out["size"] = n;
  out["repeats"] = o.repeats;
  out["frames_per_repeat"] = o.frames;
  out["method"] =
      "every engine holds its own volume; frame f goes to all before f + 1 to any, starting at engine (f + repeat) mod "
      "count; per repeat: a reset, one untimed warm-up frame (frame 0), a reset, frames 0..N-1 timed (host wall ms, "
      "submit to completion for ours); figures: per repeat the median over frames, then median and min-max across "
      "repeats; ratio = fastest peer of the repeat / ours, within the repeat";

  // Our cases (every scheme × storage the run asked for) and the peers, where verified at n.
  struct Ours {
    std::unique_ptr<ff::TsdfVolume> volume;
    std::unique_ptr<ff::ProjectiveIntegrator> integrator;
  };
  std::vector<Ours> ours;
  std::vector<Participant> all;
  ours.reserve(o.storages.size() * 3);
  for (const CaseSpec& cs : make_cases(o)) {
    if (cs.size != n) continue;
    const std::string name = "forcefield-gpu " + cs.label();
    if (!verified_in(cases, n, cs.label(), kEngineOurs)) {
      out["left_out"].push_back(name + ": not verified at this size");
      continue;
    }
    Ours& u = ours.emplace_back();
    u.volume = std::make_unique<ff::TsdfVolume>(engine, cs.config());
    u.integrator = std::make_unique<ff::ProjectiveIntegrator>(engine, *u.volume);
    ff::TsdfVolume* v = u.volume.get();
    ff::ProjectiveIntegrator* integ = u.integrator.get();
    all.push_back(
        {name, true,
         [v, integ, &w](size_t f) { integ->integrate(*v, w.frames[f].depth, w.K, w.frames[f].T_W_C, w.params); },
         [v] { v->reset(); }, [integ] { return integ->last_integration_gpu_ms(); }});
  }
  const CaseSpec average{n, ff::MergeScheme::kAverage, ff::VoxelStorage::kFloat32};
  for (auto& slot : peers) {
    if (!slot.peer) continue;
    if (!verified_in(cases, n, average.label(), slot.name)) {
      out["left_out"].push_back(slot.name + ": not verified at this size");
      continue;
    }
    slot.peer->create(average.config());
    Peer* p = slot.peer.get();
    all.push_back({slot.name, false, [p](size_t f) { p->integrate(f); }, [p] { p->reset(); }, [] { return -1.0; }});
  }

  const size_t count = all.size();
  std::vector<std::vector<double>> per_repeat_ms(count), per_repeat_gpu_ms(count);
  for (int r = 0; r < o.repeats; ++r) {
    for (auto& p : all) {
      p.reset();
      p.integrate(0);  // warm-up, untimed
      p.reset();
    }
    std::vector<std::vector<double>> wall(count), gpu(count);
    for (int f = 0; f < o.frames; ++f) {
      for (size_t k = 0; k < count; ++k) {
        const size_t e = (k + static_cast<size_t>(f + r)) % count;
        const double t0 = now_ms();
        all[e].integrate(static_cast<size_t>(f));
        wall[e].push_back(now_ms() - t0);
        if (const double g = all[e].gpu_ms(); g >= 0) gpu[e].push_back(g);
      }
    }
    for (size_t e = 0; e < count; ++e) {
      per_repeat_ms[e].push_back(median_of(wall[e]));
      if (!gpu[e].empty()) per_repeat_gpu_ms[e].push_back(median_of(gpu[e]));
      progress("%lld^3 interleaved repeat %d/%d: %s %.2f ms/frame (median of %d)", static_cast<long long>(n), r + 1,
               o.repeats, all[e].name.c_str(), per_repeat_ms[e].back(), o.frames);
    }
  }

  // Figures, and the ratios within each repeat.
  std::vector<double> fastest_peer(static_cast<size_t>(o.repeats), std::numeric_limits<double>::infinity());
  std::vector<std::string> fastest_name(static_cast<size_t>(o.repeats));
  for (size_t e = 0; e < count; ++e) {
    if (all[e].ours) continue;
    for (size_t r = 0; r < per_repeat_ms[e].size(); ++r) {
      if (per_repeat_ms[e][r] < fastest_peer[r]) {
        fastest_peer[r] = per_repeat_ms[e][r];
        fastest_name[r] = all[e].name;
      }
    }
  }
  const bool have_peer = std::any_of(all.begin(), all.end(), [](const Participant& p) { return !p.ours; });
  for (size_t e = 0; e < count; ++e) {
    json j;
    j["engine"] = all[e].name;
    j["ours"] = all[e].ours;
    j["ms_per_frame_wall"] = spread(per_repeat_ms[e]);
    if (!per_repeat_gpu_ms[e].empty()) j["ms_per_frame_gpu"] = spread(per_repeat_gpu_ms[e]);
    if (all[e].ours && have_peer) {
      std::vector<double> ratio;
      for (size_t r = 0; r < per_repeat_ms[e].size(); ++r) ratio.push_back(fastest_peer[r] / per_repeat_ms[e][r]);
      j["fastest_peer_ratio"] = spread(ratio);
      j["fastest_peer_per_repeat"] = fastest_name;
    }
    out["engines"].push_back(j);
  }
  for (auto& slot : peers) {
    if (slot.peer) slot.peer->destroy();
  }
  return out;
}

}  // namespace bench_fusion
