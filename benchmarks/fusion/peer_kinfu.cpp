// The OpenCV kinfu peer: cv::kinfu::Volume (VolumeType::TSDF, CPU path). Compiled only when
// benchmarks/CMakeLists.txt found opencv2/rgbd and libopencv_rgbd (FORCEFIELD_HAVE_KINFU).
#include <algorithm>
#include <stdexcept>

#include <opencv2/core.hpp>
#include <opencv2/core/ocl.hpp>
#include <opencv2/rgbd/volume.hpp>

#include "peer.h"

namespace bench_fusion {
namespace {

// Where kinfu's integration samples voxel (i, j, k), in voxels from the volume pose: (i, j, k + 1).
// Translating its pose by min corner + s·(½, ½, −½) makes that our centre. Found with the surface
// check's per-axis offsets (OpenCV 4.6.0, Debian 4.6.0+dfsg-12).
constexpr double kKinfuSampleShift[3] = {0.5, 0.5, -0.5};
constexpr int kKinfuMaxWeight = 254;  // its uint8 weight: maxWeight must stay < 255

// OpenCV 4.6 KinectFusion TSDF volume (cv::kinfu::Volume of VolumeType::TSDF, CPU path).
class KinfuPeer final : public Peer {
 public:
  KinfuPeer(const Workload& w, int threads) : w_(w), threads_(threads) {
    cv::ocl::setUseOpenCL(false);  // the CPU TSDFVolume, not the OpenCL one
    cv::setNumThreads(threads);
    cv_threads_ = cv::getNumThreads();
    for (const auto& f : w.frames) {
      // CV_32FC1 metres with depthFactor 1: kinfu's Depth type, so integrate() converts nothing.
      depth_.push_back(cv::Mat(w.K.height, w.K.width, CV_32FC1, const_cast<float*>(f.peer_m.data())).clone());
      cv::Matx44f T = cv::Matx44f::eye();
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) T(r, c) = static_cast<float>(f.T_W_C(r, c));  // camera → world
      poses_.push_back(T);
    }
    intr_ = cv::kinfu::Intr(static_cast<float>(w.K.fx), static_cast<float>(w.K.fy), static_cast<float>(w.K.cx),
                            static_cast<float>(w.K.cy));
  }
  void create(const ff::VolumeConfig& c) override {
    // kinfu 4.6's CPU integration samples voxel (i, j, k) at pose·(s·(i, j, k + 1)) (its z walk
    // adds the step before using the point), so a pure translation to min corner + s·(½, ½, −½)
    // puts every kinfu voxel on our voxel's centre min corner + s·(i + ½, j + ½, k + ½).
    cv::Matx44f pose = cv::Matx44f::eye();
    for (int a = 0; a < 3; ++a)
      pose(a, 3) = static_cast<float>(c.min_corner_m[a] + kKinfuSampleShift[a] * c.voxel_size_m);
    constexpr float kRaycastStepFactor = 0.25f;  // raycasting only; unused by integration
    volume_ = cv::kinfu::makeVolume(
        cv::kinfu::VolumeType::TSDF, static_cast<float>(c.voxel_size_m), pose, kRaycastStepFactor,
        static_cast<float>(c.truncation_distance_m), kKinfuMaxWeight, static_cast<float>(workload::kMaxDepth_m),
        cv::Vec3i(static_cast<int>(c.dims[0]), static_cast<int>(c.dims[1]), static_cast<int>(c.dims[2])));
    if (!volume_) throw std::runtime_error("cv::kinfu::makeVolume returned null");
    voxel_m_ = c.voxel_size_m;
  }
  void integrate(size_t f) override { volume_->integrate(depth_[f], 1.0f, poses_[f], intr_); }
  void reset() override { volume_->reset(); }
  std::vector<Eigen::Vector3d> surface_points() override {
    cv::Mat points, normals;
    volume_->fetchPointsNormals(points, normals);  // world frame (the volume pose applied)
    std::vector<Eigen::Vector3d> out;
    if (points.empty()) return out;
    CV_Assert(points.depth() == CV_32F && points.channels() >= 3);
    // fetchPointsNormals reports voxel (i, j, k) at pose·(s·(i + ½, j + ½, k + ½)), not where the
    // integration sampled it (pose·(s·(i, j, k + 1))): without this correction its points sit
    // +s/2 off the analytic surface along x and y and −s/2 along z (measured by the check below).
    const cv::Mat flat = points.reshape(1, static_cast<int>(points.total()));
    for (int r = 0; r < flat.rows; ++r) {
      const float* p = flat.ptr<float>(r);
      out.emplace_back(p[0] - 0.5 * voxel_m_, p[1] - 0.5 * voxel_m_, p[2] + 0.5 * voxel_m_);
    }
    return out;
  }
  void destroy() override { volume_ = cv::Ptr<cv::kinfu::Volume>(); }
  double bytes_per_touched_voxel() const override { return 4.0; }  // int8 tsdf + uint8 weight, read + written
  std::string description() const override {
    return "cv::kinfu::makeVolume(VolumeType::TSDF), CPU (OpenCL off), " + std::to_string(cv_threads_) +
           " threads (cv::setNumThreads(" + std::to_string(threads_) +
           "), cv::getNumThreads() = " + std::to_string(cv_threads_) + "), truncDist = mu, maxWeight " +
           std::to_string(kKinfuMaxWeight) + ", OpenCV " CV_VERSION;
  }
  std::string timed_call() const override {
    return "Volume::integrate(depth CV_32FC1 metres, depthFactor 1, cameraPose, intrinsics): the whole dense sweep";
  }
  json grid_mapping(const ff::VolumeConfig& c) const override {
    return {{"voxel_centres_coincide", true},
            {"how",
             "volume pose = translation to min_corner + s*(1/2, 1/2, -1/2) (its integration samples "
             "pose*(s*(i, j, k+1))); surface points moved by s*(-1/2, -1/2, +1/2)"},
            {"voxel_check", "not possible: cv::kinfu::Volume exposes no voxels (surface points only)"},
            {"truncDist_m", std::max(c.truncation_distance_m, 2.1 * c.voxel_size_m)}};
  }

 private:
  const Workload& w_;
  int threads_;
  int cv_threads_ = 0;
  std::vector<cv::Mat> depth_;
  std::vector<cv::Matx44f> poses_;
  cv::kinfu::Intr intr_;
  cv::Ptr<cv::kinfu::Volume> volume_;
  double voxel_m_ = 0;
};

}  // namespace

std::unique_ptr<Peer> make_kinfu_peer(const Workload& w, int threads) {
  return std::make_unique<KinfuPeer>(w, threads);
}

}  // namespace bench_fusion
