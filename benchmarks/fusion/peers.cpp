#include "peer.h"

#include <cmath>
#include <exception>
#include <functional>

#include "timing.h"

namespace bench_fusion {

std::vector<PeerSlot> make_peers(const Options& o, const Workload& w, int threads) {
  std::vector<PeerSlot> peers;
  auto add = [&](const char* name, bool built, const std::function<std::unique_ptr<Peer>()>& make,
                 const char* why_not_built = "") {
    PeerSlot slot;
    slot.name = name;
    if (!o.peers.count(name)) {
      slot.status = "skipped: not requested (--peers)";
    } else if (!built) {
      slot.status = std::string("skipped: not built (") + why_not_built + ")";
    } else {
      try {
        slot.peer = make();
        slot.status = "built";
      } catch (const std::exception& e) {
        slot.status = std::string("skipped: could not be set up: ") + e.what();
      }
    }
    peers.push_back(std::move(slot));
  };
  (void)w;
  (void)threads;
#if FORCEFIELD_HAVE_KINFU
  add(kPeerKinfu, true, [&] { return make_kinfu_peer(w, threads); });
#else
  add(kPeerKinfu, false, {}, FORCEFIELD_KINFU_NOT_BUILT);
#endif
#if FORCEFIELD_HAVE_OPEN3D
  add(kPeerO3dUniform, true, [&] { return make_open3d_peer(w, false, threads); });
  add(kPeerO3dScalable, true, [&] { return make_open3d_peer(w, true, threads); });
#else
  add(kPeerO3dUniform, false, {}, FORCEFIELD_OPEN3D_NOT_BUILT);
  add(kPeerO3dScalable, false, {}, FORCEFIELD_OPEN3D_NOT_BUILT);
#endif
  return peers;
}

PeerOutcome run_peer_case(Peer& peer, const std::string& name, const CaseRun& run, const ff::VolumeData& ref,
                          double cpu_touched, json& pe) {
  const ff::VolumeConfig& config = run.config;
  const std::string& tag = run.tag;
  const Workload& w = run.w;
  const int V = run.verify_frames;
  PeerOutcome out;
  try {
    progress("%s: %s verification (%d frames)", tag.c_str(), name.c_str(), V);
    peer.create(config);
    pe["grid_mapping"] = peer.grid_mapping(config);
    pe["timed_call"] = peer.timed_call();
    for (int f = 0; f + 1 < V; ++f) peer.integrate(size_t(f));
    PeerVoxels vox;
    std::vector<float> before;
    const bool has_voxels = peer.read_voxels(config, vox);
    if (has_voxels) before = std::move(vox.data.weight);
    vox = PeerVoxels{};  // at 512³ every copy is 0.5–1 GiB next to the peer's own volume
    peer.integrate(size_t(V - 1));
    json v;
    v["frames"] = V;
    bool surface_ok = false, voxels_ok = true;
    // The noise floor of these frames: the same extraction from the CPU reference's volume.
    const double reference_median_m = median_abs_distance_m(zero_crossings(ref, config), w.scene);
    v["surface_points"] =
        surface_points_check(peer.surface_points(), w.scene, config.voxel_size_m, reference_median_m, surface_ok);
    double touched = cpu_touched;
    std::string touched_source = "the CPU reference's measured fraction (same frame)";
    if (has_voxels && peer.read_voxels(config, vox)) {
      v["voxels_vs_cpu_reference"] = peer_voxel_check(vox, ref, config, voxels_ok);
      touched = to_d(count_changed(before, vox.data.weight)) / to_d(config.voxel_count());
      touched_source = "measured: weight changes of its own voxels around the last verification frame";
      v["touched_fraction_last_frame"] = touched;
    }
    before = {};
    vox = PeerVoxels{};
    out.verified = surface_ok && voxels_ok;
    v["passed"] = out.verified;
    pe["verification"] = v;
    progress("%s: %s %s (surface %s%s)", tag.c_str(), name.c_str(), out.verified ? "verified" : "FAILED",
             surface_ok ? "ok" : "FAILED", has_voxels ? (voxels_ok ? ", voxels ok" : ", voxels FAILED") : "");
    if (out.verified) {
      peer.reset();
      peer.integrate(0);  // warm-up, untimed
      peer.reset();
      std::vector<double> wall, gms;
      time_frames(
          tag + " " + name, run.cpu_frames, [&](size_t f) { peer.integrate(f); }, [] { return -1.0; }, wall, gms);
      pe["metrics"] =
          metrics(wall, {}, config.voxel_count(), touched, touched_source, peer.bytes_per_touched_voxel(), run.lim);
      pe["frames_timed"] = run.cpu_frames;
      if (std::isfinite(peer.prepare_ms_per_frame())) pe["excluded_prepare_ms_per_frame"] = peer.prepare_ms_per_frame();
    } else {
      pe["status"] = "not timed: verification failed";
    }
  } catch (const std::exception& e) {
    pe["status"] = std::string("error: ") + e.what();
    progress("%s: %s error: %s", tag.c_str(), name.c_str(), e.what());
    out.error = true;  // a built peer that cannot run is a bug in this file
  }
  peer.destroy();
  return out;
}

}  // namespace bench_fusion
