#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "report.h"

namespace bench_fusion {
namespace {

std::string fmt(double v, int precision) {
  if (!std::isfinite(v)) return "–";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", precision, v);
  return buf;
}
std::string fmt_ms(double v) { return fmt(v, v < 10 ? 2 : (v < 100 ? 1 : 0)); }
std::string pct(double fraction, int precision = 1) { return fmt(100.0 * fraction, precision) + " %"; }

const std::vector<std::string>& engine_order() {
  static const std::vector<std::string> order{kEngineOurs, kEngineCpu, kPeerKinfu, kPeerO3dUniform, kPeerO3dScalable};
  return order;
}

double jnum(const json& j, const char* key, double fallback = NAN) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

}  // namespace

std::string write_markdown(const json& r) {
  std::ostringstream md;
  const json& dev = r["device"];
  md << "# forcefield fusion benchmark\n\n";
  md << "- **Date (UTC):** " << r["date_utc"].get<std::string>() << "\n";
  md << "- **Device:** " << dev["name"].get<std::string>() << " (" << dev["type"].get<std::string>() << "), driver "
     << dev["driver_name"].get<std::string>() << " " << dev["driver_info"].get<std::string>() << ", Vulkan "
     << dev["api_version"].get<std::string>() << "\n";
  md << "- **CPU:** " << r["machine"]["cpu_model"].get<std::string>() << ", "
     << r["machine"]["logical_cores"].get<int>() << " logical cores, "
     << fmt(jnum(r["machine"], "memory_total_bytes") / double(1ull << 30), 1) << " GiB\n";
  md << "- **Threads:** lavapipe/LP_NUM_THREADS and peers " << r["threads"]["workers"].get<int>()
     << "; CPU reference 1 (single-threaded)";
  if (r["threads"].contains("OMP_WAIT_POLICY")) {
    const std::string policy = r["threads"]["OMP_WAIT_POLICY"].get<std::string>();
    md << "; OpenMP wait policy " << (policy.empty() ? std::string("default (spinning)") : policy) << " (set by "
       << r["threads"]["OMP_WAIT_POLICY_set_by"].get<std::string>() << ")";
  }
  md << "\n";
  auto load = [](const json& l) { return l.is_object() ? fmt(l["1_min"].get<double>(), 2) : std::string("?"); };
  md << "- **Load average (1 min):** " << load(r["machine"]["load_average_at_start"]) << " at start, "
     << load(r["machine"]["load_average_at_end"]) << " at end (other work on the machine skews the timings)\n";
  md << "- **Git:** " << r["git"]["revision"].get<std::string>() << (r["git"]["dirty"].get<bool>() ? " (dirty)" : "")
     << "\n";
  const json& lib = r["libraries"];
  md << "- **Libraries:** Vulkan headers " << lib["vulkan_headers"].get<std::string>() << ", Eigen "
     << lib["eigen"].get<std::string>() << ", OpenCV " << lib["opencv"].get<std::string>() << ", spdlog "
     << lib["spdlog"].get<std::string>() << ", Open3D " << lib["open3d"].get<std::string>() << ", "
     << lib["compiler"].get<std::string>() << "\n";
  md << "- **Command:** `" << r["command_line"].get<std::string>() << "`\n";
  md << "- **Frames:** " << r["options"]["frames"].get<int>() << " timed per case for ours, "
     << r["options"]["cpu_frames"].get<int>() << " for the CPU reference and peers; "
     << r["options"]["verify_frames"].get<int>() << " verification frames\n\n";

  const json& wl = r["workload"];
  const std::string wl_name = wl.value("name", std::string("orbit"));
  if (wl_name == "wide" || wl_name == "cluttered") {
    md << "Workload **" << wl_name << "** (frozen, `--workload " << wl_name
       << "`): 640×480 depth (render_depth, D435 noise seed 1) of " << wl["scene"].get<std::string>()
       << ", from a full orbit (" << wl["orbit"].get<std::string>()
       << "); N³ voxels over a 1.2 m cube, μ = 0.15 m. All figures are medians over frames. Every "
          "figure, per frame, is in bench.json.\n\n";
  } else {
    md << "Workload (frozen): 640×480 depth of a table + a 5 cm × 10 cm cylinder + a 10 × 6 × 5 cm box "
          "(render_depth, D435 noise seed 1) from an orbit arc (radius 0.45 m, 0.30 m up, azimuth "
          "−165° + 5°·f); N³ voxels over a 1.2 m cube, μ = 0.15 m. All figures are medians over frames. "
          "Every figure, per frame, is in bench.json.\n\n";
  }
  if (wl.value("forget_rate", 0.0) > 0) {
    md << "**Forgetting on for ours and our CPU reference** (`--forget-rate " << wl["forget_rate"].get<double>()
       << "`, threshold 0.5 μ, came seen-through, as `serve` runs by default): the peers do not forget, so the "
          "ratios to them are what a scene that changes costs us, not a like-for-like comparison.\n\n";
  }
  md << "Ours integrates in two passes: `cull.comp` classifies every 8³ block against a min/max depth "
        "pyramid of the frame (skip: outside the frustum, no valid depth, or more than μ behind the "
        "surface; free: wholly in the image, every footprint pixel valid and μ in front of it, so every "
        "voxel merges +μ without projecting; general: per-voxel projection) and appends every block it "
        "does not skip to a general or a free work list per slab; `integrate.comp` then runs once per "
        "list, specialised for it (on a CPU device as a few workgroups looping over the list, on a GPU "
        "as one workgroup per block through an indirect dispatch). Cases marked **compact16** store each voxel in "
        "4 bytes (int16 tsdf/μ, binary16 weight; `engine/include/forcefield/voxel_codec.h`) and are "
        "verified against the CPU reference run with the same rounding; the CPU reference is timed in "
        "the float32 cases only and the peers in the float32 average case.\n\n";

  const json& lim = r["limits"];
  md << "## Machine limits (measured in this run)\n\n";
  md << "| probe | GB/s | how |\n|---|---:|---|\n";
  md << "| host memcpy, 1 thread | " << fmt(lim["host_copy"]["single_thread_gb_per_s"].get<double>(), 2) << " | two "
     << lim["host_copy"]["array_bytes"].get<uint64_t>() / (1 << 20) << " MiB arrays, best of "
     << lim["host_copy"]["repeats"].get<int>() << ", read + written bytes |\n";
  md << "| host memcpy, " << lim["host_copy"]["all_threads"].get<int>() << " threads | "
     << fmt(lim["host_copy"]["all_threads_gb_per_s"].get<double>(), 2) << " | same, array split in equal parts |\n";
  md << "| Vulkan vkCmdCopyBuffer, device-local | " << fmt(jnum(lim["device_copy"], "gb_per_s"), 2) << " | "
     << lim["device_copy"]["buffer_bytes"].get<uint64_t>() / (1 << 20) << " MiB, GPU timestamps, best of "
     << lim["device_copy"]["repeats"].get<int>() << ", read + written bytes |\n\n";

  md << "## Verification (before timing)\n\n";
  md << "Every engine is verified on the first " << r["options"]["verify_frames"].get<int>()
     << " frames of the case before it is timed; one that fails is not timed and says so in every "
        "table below. One row per check.\n\n";
  md << "| size | scheme | engine | check | figure | pass |\n|---|---|---|---|---|---|\n";
  auto mm = [](const json& j, const char* key, int precision) {
    return j.contains(key) && j[key].is_number() ? fmt(j[key].get<double>() * 1e3, precision) : std::string("–");
  };
  for (const auto& c : r["cases"]) {
    const std::string size = std::to_string(c["size"].get<int>()) + "³";
    for (const std::string& name : engine_order()) {
      if (!c["engines"].contains(name)) continue;
      const json& e = c["engines"][name];
      auto row = [&](const std::string& check, const std::string& figure, bool passed) {
        md << "| " << size << " | " << c["scheme"].get<std::string>() << " | " << name << " | " << check << " | "
           << figure << " | " << (passed ? "yes" : "**NO — failed**") << " |\n";
      };
      if (!e.contains("verification")) {
        if (e.contains("status") && e["status"].get<std::string>().rfind("error", 0) == 0) {
          row("could not run", e["status"].get<std::string>(), false);
        }
        continue;
      }
      const json& v = e["verification"];
      if (v.contains("vs_cpu_reference")) {
        const json& a = v["vs_cpu_reference"];
        row("vs CPU reference, every voxel",
            pct(a["agree_fraction"].get<double>(), 3) + " agree (" +
                pct(a["agree_fraction_observed"].get<double>(), 2) + " of observed), max \\|Δ\\| " +
                fmt(a["max_abs_diff_m"].get<double>() * 1e3, 4) + " mm",
            v["passed"].get<bool>());
      } else if (v.contains("vs_analytic")) {
        const json& a = v["vs_analytic"];
        row("vs analytic scene",
            "sign " + pct(a["band_sign_agreement"].get<double>(), 2) +
                " (1 voxel ≤ \\|d\\| ≤ μ/2), median \\|error\\| " +
                fmt(a["near_surface_median_abs_error_m"].get<double>() * 1e3, 1) + " mm at \\|d\\| ≤ voxel/2",
            v["passed"].get<bool>());
      }
      if (v.contains("surface_points")) {
        const json& a = v["surface_points"];
        row("surface points vs analytic",
            std::to_string(a["points"].get<int64_t>()) + " points, median \\|d\\| " +
                mm(a, "median_abs_distance_m", 2) + " mm (CPU reference's zero crossings: " +
                mm(a, "reference_median_abs_distance_m", 2) + " mm; passes ≤ that + voxel/4)",
            a["passed"].get<bool>());
      }
      if (e.contains("grid_mapping") && !e["grid_mapping"]["voxel_centres_coincide"].get<bool>()) {
        md << "| " << size << " | " << c["scheme"].get<std::string>() << " | " << name
           << " | voxels vs CPU reference | not compared: its voxel centres do not coincide with ours at this size | – "
              "|\n";
      }
      if (v.contains("voxels_vs_cpu_reference")) {
        const json& a = v["voxels_vs_cpu_reference"];
        row("voxels vs CPU reference (" + std::to_string(a["stored_voxels_inside_cube"].get<int64_t>()) + " stored)",
            "agree: " + pct(a["agree_fraction_band"].get<double>(), 2) + " of \\|tsdf\\| < μ (median \\|Δ\\| " +
                mm(a, "median_abs_diff_band_m", 3) + " mm), " + pct(a["agree_fraction_same_weight"].get<double>(), 2) +
                " of same-weight, " + pct(a["agree_fraction_observed"].get<double>(), 2) + " of observed" +
                (a["sparse"].get<bool>() ? " (not judged: sparse)" : "") + "; coverage " +
                pct(a["coverage"].get<double>(), 2),
            a["passed"].get<bool>());
      }
    }
  }
  md << "\nA GPU voxel agrees when both volumes leave it unobserved, or both observe it with |Δtsdf| ≤ 0.1 mm "
        "and the same weight (relative 1e-4). Max |Δ| is over voxels both observe: the few whose centre "
        "projects within float rounding of a pixel border take the neighbouring pixel's depth, which "
        "differs by centimetres at depth edges. The analytic check's error near the surface is that of "
        "the projective distance (the far table is seen at a grazing angle), reported, not judged.\n\n"
        "Peers: their extracted surface points (kinfu fetchPointsNormals, Open3D ExtractPointCloud) must "
        "lie on the analytic surface (≥ 100 points, median |d| ≤ voxel/4 beyond the median |d| of the CPU "
        "reference's own zero crossings from the same frames; half a voxel between where a "
        "peer samples a voxel and where it reports it fails it, a self-consistently shifted grid does "
        "not). Open3D's voxels are also compared with the CPU reference's on our grid "
        "(average scheme, same frames), over the voxels the peer stores: a voxel agrees when both leave "
        "it unobserved, or both observe it with the same weight and |Δtsdf| ≤ 0.2 mm (Open3D stores sdf/μ; "
        "compared as metres). Pass: ≥ 98 % of the voxels with |tsdf| < μ agree (where a grid offset or a "
        "wrong pose shows; the clamped free space agrees anyway), ≥ 99 % of those both observed equally "
        "often, the peer observed ≥ 99 % of the reference's voxels with |tsdf| ≤ μ/2 (coverage: "
        "Scalable's blocks must hold the surface) and, for Uniform, ≥ 99 % of all voxels either "
        "observed. Scalable integrates each frame only into the blocks near that frame's surface "
        "points, so free-space voxels of a block a frame skips miss that observation: its "
        "all-observed figure is reported, not judged. kinfu exposes no voxels, so only its surface "
        "points are checked.\n\n";

  md << "## Integration throughput\n\n";
  md << "ms/frame: GPU = timestamps around the dispatches, wall = host submit → completion of one "
        "integrate call. Throughput and bandwidth use GPU time for ours, wall time otherwise. Touched "
        "= voxels a frame changes. Effective GB/s = touched × bytes per touched voxel + the depth "
        "image, per second (see below). Open3D Scalable runs one OpenMP parallel region per touched 16³ "
        "block (hundreds to thousands per frame), so when other work shares the cores its frames spread "
        "over orders of magnitude (min–max); the medians below are what the ratios use.\n\n";
  md << "| size | scheme | engine | ms/frame GPU | ms/frame wall | wall min–max | Gvox/s (volume) | Gvox/s (touched) | "
        "touched | eff. GB/s | of device copy | of host copy 1 thr | of host copy all thr |\n";
  md << "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& c : r["cases"]) {
    const std::string size = std::to_string(c["size"].get<int>()) + "³";
    for (const std::string& name : engine_order()) {
      if (!c["engines"].contains(name) || !c["engines"][name].contains("metrics")) continue;
      const json& m = c["engines"][name]["metrics"];
      const double gpu = m["ms_per_frame_gpu"].is_object() ? m["ms_per_frame_gpu"]["median"].get<double>() : NAN;
      md << "| " << size << " | " << c["scheme"].get<std::string>() << " | " << name << " | " << fmt_ms(gpu) << " | "
         << fmt_ms(m["ms_per_frame_wall"]["median"].get<double>()) << " | "
         << fmt_ms(m["ms_per_frame_wall"]["min"].get<double>()) << "–"
         << fmt_ms(m["ms_per_frame_wall"]["max"].get<double>()) << " | " << fmt(jnum(m, "volume_gvoxels_per_s"), 3)
         << " | " << fmt(jnum(m, "touched_gvoxels_per_s"), 3) << " | " << pct(jnum(m, "touched_fraction")) << " | "
         << fmt(jnum(m, "effective_gb_per_s"), 2) << " | " << pct(jnum(m, "fraction_of_device_copy")) << " | "
         << pct(jnum(m, "fraction_of_host_copy_1_thread")) << " | " << pct(jnum(m, "fraction_of_host_copy_all_threads"))
         << " |\n";
    }
  }
  md << "\n";

  // Ratios: peer wall ms / our wall ms (> 1: ours is faster), each of our schemes against each
  // peer's average run of the same size (the peers have no other merge rule), and against the
  // fastest verified peer of that size.
  const std::vector<std::string> peer_names{kPeerKinfu, kPeerO3dUniform, kPeerO3dScalable};
  auto wall_of = [](const json& c, const std::string& name) -> double {
    if (!c["engines"].contains(name)) return NAN;
    const json& e = c["engines"][name];
    return e.contains("metrics") ? e["metrics"]["ms_per_frame_wall"]["median"].get<double>() : NAN;
  };
  // The case a peer ran in for case c: the average case of the same size.
  auto peer_case = [&](const json& c) -> const json* {
    for (const auto& c2 : r["cases"]) {
      if (c2["size"] == c["size"] && c2["scheme"] == "average") return &c2;
    }
    return nullptr;
  };
  // Why a peer has no time in case c (short, for a table cell).
  auto why_not = [&](const json* pc, const std::string& name) -> std::string {
    if (!pc || !(*pc)["engines"].contains(name)) return "–";
    const json& e = (*pc)["engines"][name];
    const std::string st = e.contains("status") ? e["status"].get<std::string>() : "";
    if (e.contains("verification") && !e["verification"]["passed"].get<bool>()) return "**failed verification**";
    if (st.rfind("error", 0) == 0) return "**error**";
    if (st.find("not built") != std::string::npos) return "not built";
    if (st.find("not requested") != std::string::npos) return "not run";
    return "–";
  };
  md << "## What the block culling buys\n\n"
     << "Blocks of 8³ voxels as `cull.comp` classified the last timed frame, and ours on the first "
     << r["options"]["cpu_frames"].get<int>()
     << " frames again with culling off (`ProjectiveIntegrator::set_block_culling(false)`: every block is listed as "
        "general and every voxel takes the per-voxel path; the volume is bit-identical). Wall ms/frame, medians.\n\n";
  md << "| size | scheme | skipped | free space | general | ms/frame culled | ms/frame culling off | speed-up |\n"
     << "|---|---|---:|---:|---:|---:|---:|---:|\n";
  for (const json& c : r["cases"]) {
    const json& e = c["engines"][kEngineOurs];
    if (!e.contains("culling") || !e.contains("metrics")) continue;
    const json& cu = e["culling"];
    const double on = e["metrics"]["ms_per_frame_wall"]["median"].get<double>();
    md << "| " << c["size"].get<int>() << "³ | " << c["scheme"].get<std::string>() << " | ";
    if (cu.contains("blocks_last_frame")) {
      const json& b = cu["blocks_last_frame"];
      md << pct(b["skipped_fraction"].get<double>()) << " | " << pct(b["free_space_fraction"].get<double>()) << " | "
         << pct(b["general_fraction"].get<double>()) << " | ";
    } else {
      md << "– | – | – | ";
    }
    md << fmt_ms(on) << " | ";
    if (cu.contains("unculled_ms_per_frame_wall")) {
      const double off = cu["unculled_ms_per_frame_wall"]["median"].get<double>();
      md << fmt_ms(off) << " | " << fmt(off / on, 2) << "× |\n";
    } else {
      md << "– | – |\n";
    }
  }
  md << "\n";

  md << "## Ours vs each peer\n\n";
  md << "Host wall ms/frame for every engine (the same clock for all: submit → completion for ours); "
        "ratio = peer ÷ ours, so > 1 means ours is faster. The peers only have the running average "
        "(weight 1 per observation), so each of our schemes is compared with each peer's one run at the "
        "same size (its average case), and with the fastest verified peer of that size. The CPU reference "
        "is ours (double precision, single-threaded), listed last for scale, scheme for scheme.\n\n";
  md << "| size | scheme | ours (ms) |";
  for (const auto& p : peer_names) md << " " << p << " (ms) | ratio |";
  md << " fastest peer | (ms) | ratio | cpu-reference (ms) | ratio |\n|---|---|---:|";
  for (size_t i = 0; i < peer_names.size(); ++i) md << "---:|---:|";
  md << "---|---:|---:|---:|---:|\n";
  auto ratio = [](double peer, double ours) {
    return std::isfinite(peer) && std::isfinite(ours) ? fmt(peer / ours, 2) + "×" : std::string("–");
  };
  for (const auto& c : r["cases"]) {
    const double ours = wall_of(c, kEngineOurs);
    const json* pc = peer_case(c);
    md << "| " << c["size"].get<int>() << "³ | " << c["scheme"].get<std::string>() << " | " << fmt_ms(ours) << " |";
    double best = NAN;
    std::string best_name = "–";
    for (const auto& p : peer_names) {
      const double t = pc ? wall_of(*pc, p) : NAN;
      if (std::isfinite(t)) {
        md << " " << fmt_ms(t) << " | " << ratio(t, ours) << " |";
        if (!std::isfinite(best) || t < best) {
          best = t;
          best_name = p;
        }
      } else {
        md << " " << why_not(pc, p) << " | – |";
      }
    }
    const double cpu = wall_of(c, kEngineCpu);
    md << " " << best_name << " | " << fmt_ms(best) << " | " << ratio(best, ours) << " | " << fmt_ms(cpu) << " | "
       << ratio(cpu, ours) << " |\n";
  }
  md << "\n";

  if (r.contains("interleaved") && !r["interleaved"].empty()) {
    md << "## Interleaved repeats (the ratios to quote)\n\n";
    md << "Every verified engine of a size on its own volume, frame f to all of them before f + 1 to any, "
          "in an order rotating with the frame and the repeat, so that all see the same minutes of this "
          "machine; each repeat resets the volumes and fuses the frames again. Per repeat: the median host "
          "wall ms/frame; shown: the median [min–max] across repeats. Ratio = the repeat's fastest peer ÷ "
          "ours, within each repeat.\n\n";
    md << "| size | engine | repeats | ms/frame wall | ms/frame GPU | fastest peer ÷ ours |\n"
          "|---|---|---:|---:|---:|---:|\n";
    auto cell = [](const json& s, bool times) {
      if (s.is_null()) return std::string("–");
      const double m = s["median"].get<double>(), lo = s["min"].get<double>(), hi = s["max"].get<double>();
      if (times) return fmt(m, 2) + "× [" + fmt(lo, 2) + "–" + fmt(hi, 2) + "]";
      return fmt_ms(m) + " [" + fmt_ms(lo) + "–" + fmt_ms(hi) + "]";
    };
    for (const auto& iv : r["interleaved"]) {
      const std::string size = std::to_string(iv["size"].get<int>()) + "³";
      if (iv.contains("error")) {
        md << "| " << size << " | error: " << iv["error"].get<std::string>() << " | | | | |\n";
        continue;
      }
      if (!iv.contains("engines")) continue;
      for (const auto& e : iv["engines"]) {
        md << "| " << size << " | " << e["engine"].get<std::string>() << " | " << iv["repeats"].get<int>() << " | "
           << cell(e["ms_per_frame_wall"], false) << " | "
           << (e.contains("ms_per_frame_gpu") ? cell(e["ms_per_frame_gpu"], false) : std::string("–")) << " | "
           << (e.contains("fastest_peer_ratio") ? cell(e["fastest_peer_ratio"], true) : std::string("–")) << " |\n";
      }
      if (iv.contains("left_out")) {
        for (const auto& l : iv["left_out"])
          md << "| " << size << " | left out: " << l.get<std::string>() << " | | | | |\n";
      }
    }
    md << "\n";
  }

  md << "## Engines\n\n";
  for (const std::string& name : engine_order()) {
    if (!r["engines"].contains(name)) continue;
    md << "- **" << name << "**: " << r["engines"][name].get<std::string>() << "\n";
    // What its timed call includes, and what was built before timing (from its first run).
    for (const auto& c : r["cases"]) {
      if (!c["engines"].contains(name) || !c["engines"][name].contains("timed_call")) continue;
      const json& e = c["engines"][name];
      md << "  - timed: " << e["timed_call"].get<std::string>() << "\n";
      if (e.contains("grid_mapping") && e["grid_mapping"].contains("rgbd_image")) {
        md << "  - excluded: " << e["grid_mapping"]["rgbd_image"].get<std::string>() << ":";
        for (const auto& c2 : r["cases"]) {
          if (c2["engines"].contains(name) && c2["engines"][name].contains("excluded_prepare_ms_per_frame")) {
            md << " " << fmt(c2["engines"][name]["excluded_prepare_ms_per_frame"].get<double>(), 2) << " ms/frame at "
               << c2["size"].get<int>() << "³;";
          }
        }
        md << " not in its time\n";
      }
      break;
    }
  }
  md << "\n";

  md << "## Bytes model\n\n"
        "Effective bytes per frame = touched voxels × bytes per touched voxel + 640·480·4 B (one read of "
        "the depth image). Bytes per touched voxel (read + written): forcefield-gpu 8 + 8 (float tsdf, "
        "weight); cpu-reference 16 + 16 (double, double); opencv-kinfu 2 + 2 (int8 tsdf, uint8 weight); "
        "Open3D 8 + 8 (float tsdf_, weight_; its TSDFVoxel is 48 B with the unused colour and grid index, "
        "and whole cache lines move, which the model ignores). Voxels that are visited but not changed "
        "cost nothing in the model (depth reads hit the cache). Touched fraction: voxels whose weight "
        "changed between two readbacks around one frame (the last verification frame), measured on each "
        "engine's own volume for ours, the CPU reference and Open3D; kinfu (no voxel access) uses the CPU "
        "reference's figure. The fraction of a limit is effective GB/s ÷ that limit's GB/s, both counting "
        "bytes read plus bytes written.\n\n";
  md << kConventionsMarkdown;
  return md.str();
}

}  // namespace bench_fusion
