// The self-filter's depth mask: the GPU pass (shaders/depth_mask.comp) against its double-precision
// CPU twin on rendered views of the arm, the pixel convention, and every input error.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "forcefield/depth_mask.h"
#include "forcefield/error.h"
#include "scene/scene.h"
#include "self_filter_scene.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::self_filter_camera;
using testing::self_filter_views;
using testing::SelfFilterScene;

// The mask margin of these tests: 3 cm (see test_self_filter.cpp for why this size).
constexpr double kMarginM = 0.03;
// Rendered arm pixels lie on a capsule's surface to within the renderer's float depth rounding
// (|Δz| ≤ 2⁻²⁴·4 m ≈ 2.4e-7 m, times at most 2 for oblique rays) — 1e-5 m bounds it.
constexpr double kRenderedSurfaceToleranceM = 1e-5;

class DepthMaskTest : public testing::VulkanTest {};

// |distance to the segment − threshold| for the capsule nearest to deciding pixel (u, v).
double closest_margin_gap(const std::vector<MaskCapsule>& capsules, double margin_m, const Eigen::Vector3d& p_C) {
  double gap = INFINITY;
  for (const MaskCapsule& c : capsules) {
    gap = std::min(gap, std::abs(std::sqrt(capsule_segment_distance2(c, p_C)) - (c.radius_m + margin_m)));
  }
  return gap;
}

uint32_t bits(float x) { return std::bit_cast<uint32_t>(x); }

struct Parity {
  uint64_t differing = 0, masked_cpu = 0, masked_gpu = 0;
  double max_gap_m = 0;  // largest |distance − threshold| of a differing pixel
};

// Runs both and checks: untouched pixels keep their exact bits, masked ones are 0, each count is
// the number of valid pixels it zeroed, and pixels differ only within the tolerance band.
Parity check_parity(DepthMasker& masker, const DepthImage& depth, const Intrinsics& K,
                    const std::vector<MaskCapsule>& capsules, double margin_m) {
  const DepthMaskResult cpu = mask_depth_cpu(depth, K, capsules, margin_m);
  const DepthMaskResult gpu = masker.mask(depth, K, capsules, margin_m);
  EXPECT_EQ(gpu.depth.width, depth.width);
  EXPECT_EQ(gpu.depth.height, depth.height);
  Parity p{0, cpu.masked_pixels, gpu.masked_pixels, 0.0};
  uint64_t zeroed_cpu = 0, zeroed_gpu = 0;
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      const size_t i = static_cast<size_t>(v) * K.width + u;
      const float d = depth.depth_m[i];
      const bool valid = std::isfinite(d) && d > 0;
      for (const DepthImage* out : {&cpu.depth, &gpu.depth}) {
        const float o = out->depth_m[i];
        if (bits(o) != bits(d)) {
          EXPECT_TRUE(valid && o == -d) << "pixel (" << u << ", " << v << ") changed from " << d << " to " << o;
        }
      }
      zeroed_cpu += valid && cpu.depth.depth_m[i] < 0.0f;
      zeroed_gpu += valid && gpu.depth.depth_m[i] < 0.0f;
      if (bits(cpu.depth.depth_m[i]) != bits(gpu.depth.depth_m[i])) {
        ++p.differing;
        const double gap = closest_margin_gap(capsules, margin_m, unproject(K, u, v, d));
        p.max_gap_m = std::max(p.max_gap_m, gap);
        EXPECT_LE(gap, kDepthMaskGpuToleranceM)
            << "pixel (" << u << ", " << v << ") differs " << gap << " m from the threshold";
      }
    }
  }
  EXPECT_EQ(zeroed_cpu, cpu.masked_pixels);
  EXPECT_EQ(zeroed_gpu, gpu.masked_pixels);
  return p;
}

TEST_F(DepthMaskTest, GpuMatchesCpuTwinOnRenderedViewsOfTheArm) {
  const SelfFilterScene s;
  const Intrinsics K = self_filter_camera();
  DepthMasker masker(*engine);
  std::vector<Eigen::Matrix4d> views = self_filter_views();
  views.push_back(testing::self_filter_wrist_view(s));  // view 3: the fingers, close up
  int view = 0;
  for (const Eigen::Matrix4d& T_W_C : views) {
    DepthImage depth = render_depth(s.scene, K, T_W_C, testing::kSelfFilterMinDepthM, testing::kSelfFilterMaxDepthM);
    // Invalid pixels of every kind must come back untouched and uncounted.
    depth.depth_m[0] = std::numeric_limits<float>::quiet_NaN();
    depth.depth_m[1] = std::numeric_limits<float>::infinity();
    depth.depth_m[2] = -1.0f;
    const std::vector<MaskCapsule> capsules = s.body_C(T_W_C);
    const Parity p = check_parity(masker, depth, K, capsules, kMarginM);
    std::printf("view %d: %llu of %d pixels masked (CPU), %llu (GPU), %llu differ; %zu capsules, GPU pass %.3f ms\n",
                view, (unsigned long long)p.masked_cpu, K.width * K.height, (unsigned long long)p.masked_gpu,
                (unsigned long long)p.differing, capsules.size(), masker.last_gpu_ms());
    EXPECT_GT(p.masked_cpu, 3000u) << "the arm should cover a good part of view " << view;
    EXPECT_LE(p.differing, 2u);  // float rounding flips at most a pixel or two per view

    // Every pixel that sees the arm's surface is masked (already at a margin of the renderer's
    // rounding: at margin 0 about half of them would stay, their float depth a little beyond the
    // surface), and nothing farther than the margin from the arm is.
    const DepthMaskResult cpu0 = mask_depth_cpu(depth, K, capsules, kRenderedSurfaceToleranceM);
    const DepthMaskResult gpu = masker.mask(depth, K, capsules, kMarginM);
    uint64_t on_arm = 0;
    for (int v = 0; v < K.height; ++v) {
      for (int u = 0; u < K.width; ++u) {
        const float d = depth.at(u, v);
        if (!(std::isfinite(d) && d > 0)) continue;
        const Eigen::Vector3d p_W = T_W_C.topLeftCorner<3, 3>() * unproject(K, u, v, d) + T_W_C.topRightCorner<3, 1>();
        const double d_body = s.body_distance(p_W);
        if (d_body <= kRenderedSurfaceToleranceM) {
          ++on_arm;
          EXPECT_EQ(gpu.depth.at(u, v), -d) << "arm pixel (" << u << ", " << v << ") kept";
        }
        if (d_body > kMarginM + kDepthMaskGpuToleranceM) {
          EXPECT_EQ(gpu.depth.at(u, v), d) << "pixel (" << u << ", " << v << ") " << d_body << " m from the arm";
        }
      }
    }
    EXPECT_GT(on_arm, 2000u);
    EXPECT_EQ(on_arm, cpu0.masked_pixels);
    ++view;
  }
}

// Pixels placed on purpose right at the threshold: every pixel whose ray meets the sphere of
// radius + margin around a ball capsule gets the depth of that entry point, moved by up to
// ±3 µm along the optical axis (a few float steps of the depth). Decisions may differ only within
// kDepthMaskGpuToleranceM of the threshold — the band is a real bound on the float rounding, not a guess that is never
// tested. Also 64 capsules at once (the bound) on a random image.
TEST_F(DepthMaskTest, DisagreementsStayWithinTheToleranceBand) {
  const Intrinsics K = self_filter_camera();
  DepthMasker masker(*engine);
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> offset_m(-3e-6, 3e-6);
  const Eigen::Vector3d center_C(0.05, -0.03, 1.2);
  const double radius_m = 0.15, margin_m = 0.02, R = radius_m + margin_m;  // ≈ 4300 pixels
  DepthImage depth{K.width, K.height, std::vector<float>(size_t(K.width) * K.height, 0.0f)};
  int on_threshold = 0;
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      const Eigen::Vector3d ray = unproject(K, u, v, 1.0);  // z = 1: the ray parameter is the depth
      const double b = ray.dot(center_C), a = ray.squaredNorm(), c = center_C.squaredNorm() - R * R;
      const double disc = b * b - a * c;
      if (disc < 0) continue;
      depth.depth_m[size_t(v) * K.width + u] = float((b - std::sqrt(disc)) / a + offset_m(rng));
      ++on_threshold;
    }
  }
  ASSERT_GT(on_threshold, 4000);
  const std::vector<MaskCapsule> ball{{center_C, center_C, radius_m}};
  const Parity p = check_parity(masker, depth, K, ball, margin_m);
  std::printf(
      "%d pixels within 3 um of the threshold: %llu masked (CPU), %llu (GPU), %llu differ, at most %.2g m "
      "from it\n",
      on_threshold, (unsigned long long)p.masked_cpu, (unsigned long long)p.masked_gpu, (unsigned long long)p.differing,
      p.max_gap_m);
  EXPECT_GT(p.masked_cpu, uint64_t(on_threshold) / 4);  // about half the offsets are inside
  EXPECT_LT(p.masked_cpu, uint64_t(on_threshold) * 3 / 4);

  // 64 random capsules in front of the camera over a random image.
  std::uniform_real_distribution<double> xy(-0.8, 0.8), z(0.4, 2.5), r(0.01, 0.15), d(0.2, 3.0);
  std::vector<MaskCapsule> many;
  for (size_t i = 0; i < kMaxMaskCapsules; ++i) {
    const Eigen::Vector3d p0(xy(rng), xy(rng), z(rng));
    const Eigen::Vector3d p1 = i % 8 == 0 ? p0 : Eigen::Vector3d(xy(rng), xy(rng), z(rng));  // some balls
    many.push_back({p0, p1, r(rng)});
  }
  for (float& x : depth.depth_m) x = float(d(rng));
  const Parity q = check_parity(masker, depth, K, many, margin_m);
  std::printf("64 random capsules: %llu masked (CPU), %llu (GPU), %llu differ\n", (unsigned long long)q.masked_cpu,
              (unsigned long long)q.masked_gpu, (unsigned long long)q.differing);
  EXPECT_GT(q.masked_cpu, 2000u);
  EXPECT_LE(q.differing, 5u);
}

// A tiny ball at the point of pixel (u0, v0) masks exactly that pixel: the back-projection is
// unproject() (pixel centres at integer coordinates), not a half-pixel-shifted or transposed one.
TEST_F(DepthMaskTest, BackProjectionUsesTheCameraPixelConvention) {
  const Intrinsics K = self_filter_camera();
  DepthImage depth{K.width, K.height, std::vector<float>(size_t(K.width) * K.height, 0.8f)};
  DepthMasker masker(*engine);
  for (const auto& [u0, v0] : {std::pair{17, 201}, std::pair{300, 5}, std::pair{161, 119}}) {
    const Eigen::Vector3d p_C = unproject(K, u0, v0, 0.8);
    // Neighbouring pixels' points are 0.8/260 ≈ 3 mm apart; a 1 mm ball holds only this one.
    const std::vector<MaskCapsule> ball{{p_C, p_C, 1e-3}};
    for (const DepthMaskResult& r : {mask_depth_cpu(depth, K, ball, 0.0), masker.mask(depth, K, ball, 0.0)}) {
      EXPECT_EQ(r.masked_pixels, 1u);
      EXPECT_EQ(r.depth.at(u0, v0), -0.8f) << u0 << ", " << v0;
    }
    // A segment across the row v0 masks exactly the pixels of that row whose points it passes.
    const std::vector<MaskCapsule> bar{{unproject(K, 10, v0, 0.8), unproject(K, 20, v0, 0.8), 1e-3}};
    for (const DepthMaskResult& r : {mask_depth_cpu(depth, K, bar, 0.0), masker.mask(depth, K, bar, 0.0)}) {
      EXPECT_EQ(r.masked_pixels, 11u);
      for (int u = 10; u <= 20; ++u) EXPECT_EQ(r.depth.at(u, v0), -0.8f);
    }
  }
}

TEST_F(DepthMaskTest, NoCapsulesOrNothingNearLeavesTheImageUnchanged) {
  const SelfFilterScene s;
  const Intrinsics K = self_filter_camera();
  const Eigen::Matrix4d T_W_C = self_filter_views()[0];
  const DepthImage depth = render_depth(s.environment, K, T_W_C, 0.1, 4.0);
  DepthMasker masker(*engine);
  const DepthMaskResult none = masker.mask(depth, K, {}, kMarginM);
  EXPECT_EQ(none.masked_pixels, 0u);
  EXPECT_EQ(none.depth.depth_m, depth.depth_m);
  // A capsule behind the camera masks nothing.
  const std::vector<MaskCapsule> behind{{{0, 0, -1}, {0, 0.1, -1}, 0.05}};
  EXPECT_EQ(masker.mask(depth, K, behind, kMarginM).depth.depth_m, depth.depth_m);
  EXPECT_EQ(mask_depth_cpu(depth, K, behind, kMarginM).masked_pixels, 0u);
}

ErrorCode error_code(const std::function<void()>& f, std::string* message = nullptr) {
  try {
    f();
  } catch (const Error& e) {
    if (message) *message = e.what();
    return e.code();
  }
  ADD_FAILURE() << "no error";
  return ErrorCode::kIo;
}

TEST_F(DepthMaskTest, InvalidInputsAreTypedErrorsForBothImplementations) {
  const Intrinsics K = pinhole(100, 100, 31.5, 23.5, 64, 48);
  const DepthImage depth{64, 48, std::vector<float>(64 * 48, 1.0f)};
  const std::vector<MaskCapsule> ok{{{0, 0, 1}, {0, 0.1, 1}, 0.05}};
  DepthMasker masker(*engine);
  using Run =
      std::function<DepthMaskResult(const DepthImage&, const Intrinsics&, std::span<const MaskCapsule>, double)>;
  const std::vector<std::pair<const char*, Run>> runs{
      {"cpu", [](const DepthImage& d, const Intrinsics& k, std::span<const MaskCapsule> c,
                 double m) { return mask_depth_cpu(d, k, c, m); }},
      {"gpu", [&](const DepthImage& d, const Intrinsics& k, std::span<const MaskCapsule> c,
                  double m) { return masker.mask(d, k, c, m); }},
  };
  for (const auto& [name, run] : runs) {
    SCOPED_TRACE(name);
    std::string message;
    auto with = [&](auto mutate) {
      std::vector<MaskCapsule> c = ok;
      mutate(c);
      return c;
    };
    EXPECT_EQ(error_code([&] { run(depth, K, with([](auto& c) { c[0].radius_m = 0; }), 0.01); }, &message),
              ErrorCode::kInvalidArgument);
    EXPECT_EQ(message, "depth mask: capsules[0]: radius must be finite and > 0");
    EXPECT_EQ(error_code([&] { run(depth, K, with([](auto& c) { c[0].radius_m = -0.1; }), 0.01); }),
              ErrorCode::kInvalidArgument);
    EXPECT_EQ(error_code([&] { run(depth, K, with([](auto& c) { c[0].radius_m = NAN; }), 0.01); }),
              ErrorCode::kInvalidArgument);
    EXPECT_EQ(error_code([&] { run(depth, K, with([](auto& c) { c[0].radius_m = INFINITY; }), 0.01); }),
              ErrorCode::kInvalidArgument);
    EXPECT_EQ(error_code([&] { run(depth, K, with([](auto& c) { c[0].p1_C_m.y() = NAN; }), 0.01); }, &message),
              ErrorCode::kInvalidArgument);
    EXPECT_EQ(message, "depth mask: capsules[0]: ends must be finite");
    EXPECT_EQ(error_code([&] { run(depth, K, ok, -0.01); }, &message), ErrorCode::kInvalidArgument);
    EXPECT_EQ(message, "depth mask: margin_m must be finite and >= 0");
    EXPECT_EQ(error_code([&] { run(depth, K, ok, NAN); }), ErrorCode::kInvalidArgument);
    EXPECT_EQ(error_code([&] { run(depth, K, ok, INFINITY); }), ErrorCode::kInvalidArgument);
    const std::vector<MaskCapsule> too_many(kMaxMaskCapsules + 1, ok[0]);
    EXPECT_EQ(error_code([&] { run(depth, K, too_many, 0.01); }, &message), ErrorCode::kInvalidArgument);
    EXPECT_EQ(message, "depth mask: 65 capsules exceed kMaxMaskCapsules = 64");
    const std::vector<MaskCapsule> at_bound(kMaxMaskCapsules, ok[0]);
    EXPECT_EQ(run(depth, K, at_bound, 0.01).masked_pixels, mask_depth_cpu(depth, K, ok, 0.01).masked_pixels);
    Intrinsics bad_K = K;
    bad_K.fx = 0;
    EXPECT_EQ(error_code([&] { run(depth, bad_K, ok, 0.01); }), ErrorCode::kInvalidIntrinsics);
    bad_K = K;
    bad_K.cy = NAN;
    EXPECT_EQ(error_code([&] { run(depth, bad_K, ok, 0.01); }), ErrorCode::kInvalidIntrinsics);
    const Intrinsics other_size = pinhole(100, 100, 31.5, 23.5, 64, 47);
    EXPECT_EQ(error_code([&] { run(depth, other_size, ok, 0.01); }), ErrorCode::kImageSizeMismatch);
    DepthImage short_image = depth;
    short_image.depth_m.pop_back();
    EXPECT_EQ(error_code([&] { run(short_image, K, ok, 0.01); }), ErrorCode::kImageSizeMismatch);
  }
  // A bad pose for the world → camera conversion.
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 0) = 2;
  EXPECT_EQ(error_code([&] { mask_capsule_from_world({0, 0, 0}, {0, 0, 1}, 0.1, T); }), ErrorCode::kInvalidPose);
  // After the errors the masker still works (nothing was left half done).
  EXPECT_EQ(masker.mask(depth, K, ok, 0.01).masked_pixels, mask_depth_cpu(depth, K, ok, 0.01).masked_pixels);
}

// The image buffers grow with the image: a larger image after a smaller one, then the smaller again.
TEST_F(DepthMaskTest, ImagesOfDifferentSizesShareOneMasker) {
  const SelfFilterScene s;
  DepthMasker masker(*engine);
  const Eigen::Matrix4d T_W_C = self_filter_views()[1];
  for (const Intrinsics& K :
       {pinhole(130, 128, 79.5, 59.5, 160, 120), self_filter_camera(), pinhole(130, 128, 79.5, 59.5, 160, 120)}) {
    const DepthImage depth = render_depth(s.scene, K, T_W_C, 0.1, 4.0);
    const Parity p = check_parity(masker, depth, K, s.body_C(T_W_C), kMarginM);
    EXPECT_GT(p.masked_gpu, 500u);
  }
}

}  // namespace
}  // namespace forcefield
