#pragma once
// The peers of bench_fusion: the interface each adapter implements (peer_kinfu.cpp,
// peer_open3d.cpp; each compiled in only when its library was found at configure time), the set
// this run asked for, and the harness that verifies and times one peer in one case.
//
// Conventions mapped for the peers: kConventionsMarkdown (report_conventions.cpp; bench.md's last
// section, and docs/bench.md) is the full list. In short:
//  pose:   ours and kinfu camera → world (T_W_C); Open3D's extrinsic world → camera (T_C_W).
//  depth:  metres, float, invalid = 0 (what our upload also maps NaN/±inf/≤ min/> max to):
//          kinfu a CV_32FC1 Mat with depthFactor 1; Open3D an RGBDImage from
//          CreateFromColorAndDepth(dummy 3×8-bit colour, float depth, depth_scale 1, depth_trunc
//          3.0 m + 1 ulp), NoColor volumes. Built untimed in Peer::create().
//  truncation: μ = 0.15 m everywhere. Ours stores metres clamped to ≤ μ and skips sdf < −μ;
//          Open3D (sdf_trunc = μ) skips sdf ≤ −μ, stores min(1, sdf/μ); kinfu (truncDist = μ,
//          internally max(μ, 2.1 voxels)) skips sdf < −μ, stores min(1, sdf/μ) as int8.
//  voxel centre: ours min_corner + s·(i + ½); Open3D Uniform identical (origin = min corner);
//          Open3D Scalable is anchored at the world origin (s·(g + ½)) and coincides with ours when
//          min_corner/s is integral (N divisible by 4 here); kinfu 4.6's CPU integration samples
//          voxel (i, j, k) at pose·(s·(i, j, k + 1)), so its volume pose is a translation to
//          min_corner + s·(½, ½, −½) and its fetchPointsNormals points are moved by s·(−½, −½, +½).
//  projection: ours and Open3D nearest pixel; kinfu bilinear depth. sdf: ours (d − z)·‖p_C‖/z per
//          voxel; Open3D the pixel's ray-length factor; kinfu (SIMD path) the voxel's.
//  merge:  kinfu and Open3D only have the running average (weight 1 per observation; kinfu caps
//          the uint8 weight at 254, more than the frames used; Open3D does not cap); they run in
//          the "average" case of each size, and every scheme of ours is compared with that run.
//  extent: Uniform and kinfu cover exactly our cube. Scalable is unbounded: its depth has the
//          pixels whose back-projected point lies outside the cube grown by μ set to 0.
//  threads: lavapipe uses LP_NUM_THREADS (default: all cores); kinfu (cv::setNumThreads) and
//          Open3D (OMP_NUM_THREADS set in-process + omp_set_num_threads: its loops take
//          num_threads(EstimateMaxThreads()), the physical core count unless that variable is set)
//          get that count; the CPU reference is single-threaded. kinfu runs with OpenCL off.
//  reset:  Open3D 0.16's UniformTSDFVolume::Reset() clears its voxel vector (a following Integrate
//          writes past it), so its reset is a new volume.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cases.h"
#include "common.h"
#include "machine.h"
#include "options.h"
#include "verification.h"
#include "workload.h"

namespace bench_fusion {

// A peer fuses the workload's frames into a volume of a given config; the harness verifies and
// times it. Everything a peer needs per frame that is not its integration call (input images in
// its format, poses in its convention) is built in create(), untimed; prepare_ms_per_frame() says
// what that costs, for the record.
class Peer {
 public:
  virtual ~Peer() = default;
  virtual void create(const ff::VolumeConfig& config) = 0;
  virtual void integrate(size_t frame) = 0;  // the timed call
  virtual void reset() = 0;                  // an empty volume of the same config (untimed)
  virtual std::vector<Eigen::Vector3d> surface_points() = 0;
  // The peer's voxels on our grid, when it exposes them and its voxel centres coincide with ours
  // (false otherwise: then only its surface points are checked).
  virtual bool read_voxels(const ff::VolumeConfig&, PeerVoxels&) { return false; }
  virtual void destroy() = 0;
  virtual double bytes_per_touched_voxel() const = 0;
  virtual std::string description() const = 0;
  virtual std::string timed_call() const = 0;  // what one timed frame includes
  virtual json grid_mapping(const ff::VolumeConfig& config) const = 0;
  virtual double prepare_ms_per_frame() const { return NAN; }
};

#if FORCEFIELD_HAVE_KINFU
// OpenCV 4.6's KinectFusion TSDF volume (peer_kinfu.cpp).
std::unique_ptr<Peer> make_kinfu_peer(const Workload& w, int threads);
#endif
#if FORCEFIELD_HAVE_OPEN3D
// Open3D 0.16's UniformTSDFVolume, or ScalableTSDFVolume when `scalable` (peer_open3d.cpp).
std::unique_ptr<Peer> make_open3d_peer(const Workload& w, bool scalable, int threads);
#endif

struct PeerSlot {
  std::string name;
  std::string status;  // "built" | "skipped: …"
  std::unique_ptr<Peer> peer;
};

// One slot per known peer, in table order: built, or why not (not requested, not built, failed
// to set up).
std::vector<PeerSlot> make_peers(const Options& o, const Workload& w, int threads);

// One peer in one case: verification on V frames (surface points vs the analytic scene, and its
// voxels vs the CPU reference's `ref` where its grid coincides with ours), its own touched
// fraction where it exposes voxels, then — only if verified — a fresh volume, one untimed warm-up
// frame, a reset, and the timed frames.
struct PeerOutcome {
  bool verified = false;
  bool error = false;
};

PeerOutcome run_peer_case(Peer& peer, const std::string& name, const CaseRun& run, const ff::VolumeData& ref,
                          double cpu_touched, json& pe);

}  // namespace bench_fusion
