#pragma once
// The force pass on the GPU (shaders/force.comp): forces at many control points in one dispatch
// and one readback, plus the wrench of eq. 16–18 combined on the host in double precision.
//
// Thread safety: one thread at a time per ForceQuery object; any number of ForceQuery objects, on
// one volume or several, may run on different threads at once, concurrently with the volume's
// owner thread integrating, resetting or writing it (tsdf_volume.h). A query must be destroyed
// before its volume. Tested in tests/engine/test_threading.cpp. What a query sees meanwhile:
// - kDevice, one queue (lavapipe, or EngineOptions::use_second_queue = false): each submit holds
//   the engine's queue lock, and the query sees the volume as of whole frames: every integration
//   submitted before the query's submit is complete in what it reads, none after it is; the query
//   waits behind an integration already submitted.
// - kDevice, a second compute queue (Engine::separate_query_queue()): the query runs on its own
//   queue and never waits behind an integration; like kHost it then sees each voxel of a frame in
//   flight before or after its update, and reset()/write() show as consistent = false. UNTESTED ON
//   HARDWARE (no device with two queues was available), and the per-voxel atomicity argued for
//   kHost below is not argued for force.comp's loads racing integrate.comp's stores.
// - kHost: the query reads the volume's memory directly and never waits for the queue. Every
//   completed integration is visible; voxels of a frame still being integrated may be seen before
//   or after their update, some voxels of that frame updated and others not — but never a voxel
//   half updated: its (tsdf_m, weight) pair is always one the voxel held. Why: the host loads a
//   float32 voxel with ONE relaxed 64-bit atomic load and splits it (a compact16 voxel with one
//   32-bit load); the voxels are naturally aligned, aligned 8-byte (4-byte) accesses are
//   single-copy atomic on x86-64 and AArch64, and the writer, integrate.comp's shaderInt64 build,
//   stores each float32 voxel as one 64-bit element (a component of a u64vec4 on the aligned
//   path, one uint64_t on the unaligned one) — compact16 as one uint. So kHost on a float32 volume
//   needs DeviceInfo::shader_int64: without it kAuto picks kDevice and an explicit kHost throws
//   Error{kDeviceLimit}. (The Vulkan memory model itself promises nothing for a non-atomic store
//   racing with a host read; the argument rests on the driver not splitting an aligned 64-bit
//   element — checked on llvmpipe by tests/engine/test_threading.cpp (TornFree…), assumed
//   elsewhere. A unified-memory GPU would be the other place kHost runs.)
// - Both: the map state read before the first voxel comes back with the result (QueriedMap,
//   ForceQueryResult::map_state), and `consistent` says that no reset() or write() overlapped.

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/tsdf_volume.h"

namespace forcefield {

/// Where the force pass runs.
enum class ForceBackend {
  kAuto,    // kHost on a CPU device (lavapipe) whose volume memory the host can read and whose
            // integration writes whole voxels (compact16, or float32 with shaderInt64), else kDevice
  kDevice,  // shaders/force.comp on the device
  kHost,    // the reference computation on the host, reading the volume's memory in place
};
const char* to_string(ForceBackend backend) noexcept;

struct ForceQueryOptions {
  ForceBackend backend = ForceBackend::kAuto;
};

/// What a query saw of the volume's map state (TsdfVolume::map_state()).
struct QueriedMap {
  MapState state;  // read before the query read its first voxel
  /// state.generation was even and still the volume's generation after the last voxel was read:
  /// no reset() or write() overlapped the query, so every voxel it read comes from integrated
  /// frames (some of a frame in flight possibly, see above). False: the results may mix voxels
  /// from before and after a reset()/write(); discard or repeat them.
  bool consistent = false;
};

struct ForceQueryResult {
  std::vector<ForceResult> points;  // one per control point, in order
  Wrench wrench;                    // eq. 16–18 about the reference frame R
  double gpu_ms = -1.0;             // GPU time of the dispatch (negative if no timestamps)
  MapState map_state;               // QueriedMap::state: read before the first voxel
  bool consistent = false;          // QueriedMap::consistent
};

class ForceQuery {
 public:
  /// Binds the volume's slabs. Throws Error{kDeviceLimit} when the device lacks the shared
  /// memory or storage-buffer bindings the pass needs, or kHost is asked for a volume the host
  /// cannot read or, float32 without shaderInt64, could read torn (see above).
  ForceQuery(Engine& engine, const TsdfVolume& volume, const ForceQueryOptions& options = {});
  ~ForceQuery();
  ForceQuery(const ForceQuery&) = delete;
  ForceQuery& operator=(const ForceQuery&) = delete;

  /// Forces at up to kMaxControlPoints control points p_cp_W (world frame, metres). Validates
  /// like compute_forces_cpu (Error{kInvalidArgument} naming the parameter or point index) and
  /// changes nothing on error; a point outside the volume is a status.
  std::vector<ForceResult> compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params);

  /// compute() into out[0, p_cp_W.size()) (out.size() must be p_cp_W.size()): on the host path
  /// this allocates nothing once the workspace has seen (n, σ), for control loops. Returns the map
  /// state read before the first voxel and whether it held to the last (QueriedMap).
  QueriedMap compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params, std::span<ForceResult> out);

  /// compute() plus the wrench about the frame R at pose T_W_R, clamped to f_max (eq. 16–18).
  ForceQueryResult query(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                         const Eigen::Matrix4d& T_W_R, double f_max);

  /// kHost only: the stored voxels ijk[v] = {i, j, k} into out[v], each read the way the host
  /// path reads voxels (read_voxels_from_slabs: one atomic load of its word), with the map state
  /// before and whether it held (QueriedMap). For monitoring a live volume and for the threading
  /// tests. Error{kDeviceLimit} on the device backend; Error{kInvalidArgument} naming the entry
  /// for a voxel outside the volume or out.size() != ijk.size(). Allocates nothing.
  QueriedMap read_voxels(std::span<const std::array<int64_t, 3>> ijk, std::span<VoxelSample> out);

  double last_gpu_ms() const { return last_gpu_ms_; }
  ForceBackend backend() const { return backend_; }

  struct Impl;

 private:
  Engine& engine_;
  const TsdfVolume& volume_;
  double last_gpu_ms_ = -1.0;
  ForceBackend backend_ = ForceBackend::kDevice;
  std::vector<const void*> host_slabs_;  // kHost: the volume's mapped slabs (layout: config().storage)
  ForceWorkspace host_workspace_;        // kHost: kernels and scratch reused across calls
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
