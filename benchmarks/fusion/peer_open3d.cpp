// The Open3D peers: open3d-uniform and open3d-scalable, one adapter over Open3D's legacy
// TSDFVolume (the two differ in the volume made, the scalable crop and how voxels are read).
// Compiled only when benchmarks/CMakeLists.txt found Open3D (FORCEFIELD_HAVE_OPEN3D).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include <open3d/camera/PinholeCameraIntrinsic.h>
#include <open3d/geometry/Image.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/RGBDImage.h>
#include <open3d/pipelines/integration/ScalableTSDFVolume.h>
#include <open3d/pipelines/integration/UniformTSDFVolume.h>
#include <open3d/utility/Parallel.h>
#if __has_include(<open3d/Open3DConfig.h>)
#include <open3d/Open3DConfig.h>
#endif
#if FORCEFIELD_HAVE_OPENMP
#include <omp.h>
#endif

#include "peer.h"

namespace bench_fusion {
namespace {

constexpr double kO3dDepthScale = 1.0;  // its depth image holds metres already (float)
// RGBDImage::CreateFromColorAndDepth zeroes depth >= depth_trunc: just above our 3.0 m maximum.
const double kO3dDepthTrunc_m = std::nextafter(workload::kMaxDepth_m, 2 * workload::kMaxDepth_m);
constexpr int kO3dUnitResolution = 16;      // ScalableTSDFVolume's volume_unit_resolution (its default)
constexpr int kO3dDepthSamplingStride = 4;  // ScalableTSDFVolume's depth_sampling_stride (its default)

// Open3D 0.16 legacy integration pipeline: UniformTSDFVolume (dense) or ScalableTSDFVolume
// (hashed blocks of 16³).
class Open3dPeer final : public Peer {
 public:
  Open3dPeer(const Workload& w, bool scalable, int threads)
      : w_(w), scalable_(scalable), threads_(threads), intr_(w.K.width, w.K.height, w.K.fx, w.K.fy, w.K.cx, w.K.cy) {
    // Open3D 0.16's integration loops are `omp parallel for num_threads(EstimateMaxThreads())`, and
    // EstimateMaxThreads() is the number of physical cores unless OMP_NUM_THREADS (or OMP_DYNAMIC)
    // is set, when it is omp_get_max_threads(). So: the variable for Open3D's test (libgomp read
    // its environment at start-up already) and omp_set_num_threads for the count it then returns.
    setenv("OMP_NUM_THREADS", std::to_string(threads).c_str(), 1);
#if FORCEFIELD_HAVE_OPENMP
    omp_set_num_threads(threads);  // the calling thread's nthreads ICV: Open3D runs on this thread
#endif
    o3d_threads_ = open3d::utility::EstimateMaxThreads();
    for (const auto& f : w.frames) extrinsics_.push_back(f.T_W_C.inverse());  // world → camera (T_C_W)
  }
  void create(const ff::VolumeConfig& c) override {
    config_ = c;
    images_.clear();
    std::vector<double> prepare_ms;
    cropped_pixels_ = valid_pixels_ = 0;
    for (size_t f = 0; f < w_.frames.size(); ++f) images_.push_back(make_image(f, c, prepare_ms));
    std::sort(prepare_ms.begin(), prepare_ms.end());
    prepare_ms_ = prepare_ms.empty() ? NAN : prepare_ms[prepare_ms.size() / 2];  // median: the first call warms up
    make_volume();
  }
  void integrate(size_t f) override { volume_->Integrate(*images_[f], intr_, extrinsics_[f]); }
  void reset() override {
    if (scalable_) {
      volume_->Reset();  // drops every block
    } else {
      // Open3D 0.16's UniformTSDFVolume::Reset() is voxels_.clear(): the next Integrate would write
      // past an empty vector. A new volume is the reset (allocated and zeroed untimed, as ours).
      volume_.reset();
      make_volume();
    }
  }
  std::vector<Eigen::Vector3d> surface_points() override {
    const auto cloud = volume_->ExtractPointCloud();
    return cloud ? cloud->points_ : std::vector<Eigen::Vector3d>{};
  }
  bool read_voxels(const ff::VolumeConfig& c, PeerVoxels& out) override {
    std::array<int64_t, 3> offset{};
    if (!grid_offset(c, offset)) return false;
    const double mu = c.truncation_distance_m;
    out.data = ff::VolumeData::box({0, 0, 0}, c.dims);
    out.stored.assign(out.data.weight.size(), 0);
    out.stored_inside = out.stored_outside = 0;
    out.sparse = scalable_;
    auto put = [&](int64_t i, int64_t j, int64_t k, const open3d::geometry::TSDFVoxel& vox) {
      if (i < 0 || j < 0 || k < 0 || i >= c.dims[0] || j >= c.dims[1] || k >= c.dims[2]) {
        ++out.stored_outside;
        return;
      }
      const auto n = static_cast<size_t>(out.data.index(i, j, k));
      out.data.tsdf_m[n] = vox.weight_ > 0 ? static_cast<float>(vox.tsdf_ * mu) : static_cast<float>(mu);
      out.data.weight[n] = vox.weight_;
      out.stored[n] = 1;
      ++out.stored_inside;
    };
    if (!scalable_) {
      const auto& u = static_cast<const open3d::pipelines::integration::UniformTSDFVolume&>(*volume_);
      const int64_t r = u.resolution_;
      for (int64_t i = 0; i < r; ++i)
        for (int64_t j = 0; j < r; ++j)
          for (int64_t k = 0; k < r; ++k)
            put(i, j, k, u.voxels_[static_cast<size_t>(u.IndexOf(int(i), int(j), int(k)))]);
      return true;
    }
    // Scalable: block b holds global voxels 16·b + (0 … 15); global voxel g has its centre at
    // s·(g + ½), ours i at min_corner + s·(i + ½), so i = g − min_corner/s = g + offset.
    const auto& sc = static_cast<const open3d::pipelines::integration::ScalableTSDFVolume&>(*volume_);
    for (const auto& [index, unit] : sc.volume_units_) {
      if (!unit.volume_) continue;
      const auto& u = *unit.volume_;
      const int64_t r = u.resolution_;
      for (int64_t a = 0; a < r; ++a)
        for (int64_t b = 0; b < r; ++b)
          for (int64_t d = 0; d < r; ++d)
            put(index.x() * r + a + offset[0], index.y() * r + b + offset[1], index.z() * r + d + offset[2],
                u.voxels_[static_cast<size_t>(u.IndexOf(int(a), int(b), int(d)))]);
    }
    return true;
  }
  void destroy() override {
    volume_.reset();
    images_.clear();
  }
  double bytes_per_touched_voxel() const override { return 16.0; }  // float tsdf_ + weight_, read + written
  std::string description() const override {
    std::string s = scalable_
                        ? "open3d::pipelines::integration::ScalableTSDFVolume(voxel_length s, sdf_trunc mu, NoColor, "
                          "volume_unit_resolution " +
                              std::to_string(kO3dUnitResolution) + ", depth_sampling_stride " +
                              std::to_string(kO3dDepthSamplingStride) + ")"
                        : "open3d::pipelines::integration::UniformTSDFVolume(length N*s, resolution N, sdf_trunc mu, "
                          "NoColor, origin min_corner)";
    s += ", " + std::to_string(o3d_threads_) + " OpenMP threads (OMP_NUM_THREADS=" + std::to_string(threads_) +
#if FORCEFIELD_HAVE_OPENMP
         " and omp_set_num_threads(" + std::to_string(threads_) + ")" +
#else
         " only: OpenMP not found at configure time" +
#endif
         "; open3d::utility::EstimateMaxThreads() = " + std::to_string(o3d_threads_) + ")";
    s += ", TSDFVoxel " + std::to_string(sizeof(open3d::geometry::TSDFVoxel)) + " B";
#ifdef OPEN3D_VERSION
    s += ", Open3D " OPEN3D_VERSION;
#endif
    return s;
  }
  std::string timed_call() const override {
    return scalable_ ? "ScalableTSDFVolume::Integrate(RGBDImage, intrinsic, extrinsic): its distance-multiplier "
                       "image, the point cloud of every 4th pixel, block lookup and allocation, and the sweep of "
                       "every touched 16^3 block; the RGBD image construction is excluded"
                     : "UniformTSDFVolume::Integrate(RGBDImage, intrinsic, extrinsic): its distance-multiplier "
                       "image and the whole dense sweep; the RGBD image construction is excluded";
  }
  json grid_mapping(const ff::VolumeConfig& c) const override {
    json j;
    std::array<int64_t, 3> offset{};
    const bool ok = grid_offset(c, offset);
    j["voxel_centres_coincide"] = ok;
    if (scalable_) {
      j["how"] =
          "Scalable's grid is fixed at the world origin: global voxel g has its centre at s*(g + 1/2); "
          "it coincides with ours (min_corner + s*(i + 1/2)) when min_corner/s is an integer vector, "
          "then i = g - min_corner/s";
      if (ok) j["global_voxel_of_our_voxel_0"] = {-offset[0], -offset[1], -offset[2]};
      j["extent"] =
          "unbounded: depth pixels whose point lies outside the cube grown by mu are set to 0 "
          "(so it allocates blocks for our region only); blocks it allocates outside are not compared";
      j["cropped_valid_pixels_fraction"] = valid_pixels_ ? to_d(cropped_pixels_) / to_d(valid_pixels_) : 0.0;
    } else {
      j["how"] =
          "origin = min_corner, length = N*s: its voxel (x, y, z) has its centre at origin + s*(x + 1/2, "
          "y + 1/2, z + 1/2), x-major with z fastest, exactly ours";
    }
    j["voxel_check"] =
        ok ? "every voxel it stores vs the CPU reference" : "not possible (grids differ): surface points only";
    j["rgbd_image"] = "RGBDImage::CreateFromColorAndDepth(dummy 3x8-bit colour, float depth in metres, depth_scale " +
                      fmt_num(kO3dDepthScale) + ", depth_trunc " + fmt_num(kO3dDepthTrunc_m) +
                      " m, convert_rgb_to_intensity false), built before timing (median ms per frame)";
    j["prepare_ms_per_frame"] = prepare_ms_;
    return j;
  }
  double prepare_ms_per_frame() const override { return prepare_ms_; }

 private:
  static std::string fmt_num(double v) {
    std::ostringstream os;
    os.precision(17);
    os << v;
    return os.str();
  }
  // The shift from Open3D's global voxel index to ours, when the grids coincide (Uniform: always,
  // offset 0).
  bool grid_offset(const ff::VolumeConfig& c, std::array<int64_t, 3>& offset) const {
    offset = {0, 0, 0};
    if (!scalable_) return true;
    for (int a = 0; a < 3; ++a) {
      const double g = -c.min_corner_m[a] / c.voxel_size_m;
      offset[a] = std::llround(g);
      if (std::abs(g - to_d(offset[a])) > 1e-6) return false;
    }
    return true;
  }
  void make_volume() {
    namespace integ = open3d::pipelines::integration;
    const ff::VolumeConfig& c = config_;
    if (c.dims[0] != c.dims[1] || c.dims[0] != c.dims[2]) throw std::runtime_error("Open3D peers need a cubic volume");
    if (scalable_) {
      volume_ = std::make_unique<integ::ScalableTSDFVolume>(c.voxel_size_m, c.truncation_distance_m,
                                                            integ::TSDFVolumeColorType::NoColor, kO3dUnitResolution,
                                                            kO3dDepthSamplingStride);
    } else {
      volume_ = std::make_unique<integ::UniformTSDFVolume>(c.voxel_size_m * to_d(c.dims[0]),
                                                           static_cast<int>(c.dims[0]), c.truncation_distance_m,
                                                           integ::TSDFVolumeColorType::NoColor, c.min_corner_m);
    }
  }
  std::shared_ptr<open3d::geometry::RGBDImage> make_image(size_t f, const ff::VolumeConfig& c,
                                                          std::vector<double>& prepare_ms) {
    const Frame& fr = w_.frames[f];
    std::vector<float> d = fr.peer_m;
    if (scalable_) {
      // Unbounded volume: drop the pixels whose surface point lies outside our cube grown by μ.
      const Eigen::Vector3d lo = c.min_corner_m - Eigen::Vector3d::Constant(c.truncation_distance_m);
      const Eigen::Vector3d hi = c.min_corner_m +
                                 Eigen::Vector3d(to_d(c.dims[0]), to_d(c.dims[1]), to_d(c.dims[2])) * c.voxel_size_m +
                                 Eigen::Vector3d::Constant(c.truncation_distance_m);
      for (int v = 0; v < w_.K.height; ++v) {
        for (int u = 0; u < w_.K.width; ++u) {
          float& z = d[static_cast<size_t>(v) * static_cast<size_t>(w_.K.width) + static_cast<size_t>(u)];
          if (z <= 0) continue;
          ++valid_pixels_;
          const Eigen::Vector3d p_C = ff::unproject(w_.K, u, v, z);
          const Eigen::Vector3d p_W = fr.T_W_C.topLeftCorner<3, 3>() * p_C + fr.T_W_C.topRightCorner<3, 1>();
          if ((p_W.array() < lo.array()).any() || (p_W.array() > hi.array()).any()) {
            z = 0;
            ++cropped_pixels_;
          }
        }
      }
    }
    // What a caller hands Open3D: a colour image (unused with NoColor, but RGBDImage has one) and
    // a depth image in its units, made into an RGBDImage with depth_scale / depth_trunc.
    open3d::geometry::Image depth, color;
    depth.Prepare(w_.K.width, w_.K.height, 1, 4);
    color.Prepare(w_.K.width, w_.K.height, 3, 1);
    std::memcpy(depth.data_.data(), d.data(), d.size() * sizeof(float));
    const double t0 = now_ms();
    auto rgbd = open3d::geometry::RGBDImage::CreateFromColorAndDepth(color, depth, kO3dDepthScale, kO3dDepthTrunc_m,
                                                                     /*convert_rgb_to_intensity=*/false);
    prepare_ms.push_back(now_ms() - t0);
    if (!rgbd || rgbd->depth_.bytes_per_channel_ != 4) throw std::runtime_error("CreateFromColorAndDepth failed");
    return rgbd;
  }

  const Workload& w_;
  bool scalable_;
  int threads_;
  int o3d_threads_ = 0;
  ff::VolumeConfig config_;
  open3d::camera::PinholeCameraIntrinsic intr_;
  std::vector<Eigen::Matrix4d> extrinsics_;
  std::vector<std::shared_ptr<open3d::geometry::RGBDImage>> images_;
  std::unique_ptr<open3d::pipelines::integration::TSDFVolume> volume_;
  double prepare_ms_ = NAN;
  int64_t cropped_pixels_ = 0, valid_pixels_ = 0;
};

}  // namespace

std::unique_ptr<Peer> make_open3d_peer(const Workload& w, bool scalable, int threads) {
  return std::make_unique<Open3dPeer>(w, scalable, threads);
}

}  // namespace bench_fusion
