// The RealSense D435 noise model.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "forcefield/error.h"
#include "scene/d435_noise.h"

namespace forcefield {
namespace {

constexpr double kF = 600.0;  // px; f·B = 30 px·m with the default 5 cm baseline
constexpr int kW = 640, kH = 480;

DepthImage wall(float z_m) {
  DepthImage d;
  d.width = kW;
  d.height = kH;
  d.depth_m.assign(size_t(kW) * kH, z_m);
  return d;
}

struct Stats {
  double mean = 0, stddev = 0;
  int n = 0;
};
Stats difference_stats(const DepthImage& noisy, const DepthImage& clean) {
  double sum = 0, sum2 = 0;
  int n = 0;
  for (size_t i = 0; i < noisy.depth_m.size(); ++i) {
    if (noisy.depth_m[i] == 0) continue;
    const double e = double(noisy.depth_m[i]) - double(clean.depth_m[i]);
    sum += e;
    sum2 += e * e;
    ++n;
  }
  const double mean = sum / n;
  return {mean, std::sqrt((sum2 - n * mean * mean) / (n - 1)), n};
}

// σ_z = z²·0.08/(600·0.05): 0.667 mm at 0.5 m, 2.67 mm at 1 m, 10.7 mm at 2 m. The 1 mm
// quantisation adds (uniform rounding error, Sheppard's correction) a variance of q²/12, i.e.
// σ_q = 0.289 mm: at 0.5 m that raises the standard deviation to 0.727 mm (+9 %, so it matters
// there: we compare against sqrt(σ² + q²/12) and, separately, check the unquantised noise
// against σ alone); at 1 m it is +0.6 % and at 2 m +0.04 %. About 300 000 pixels per wall give
// a sampling error of the standard deviation of ~0.13 %.
TEST(D435Noise, StandardDeviationMatchesTheStereoFormula) {
  const D435NoiseParams params;
  for (float z : {0.5f, 1.0f, 2.0f}) {
    const DepthImage clean = wall(z);
    const double sigma = d435_depth_sigma_m(z, kF, params);
    EXPECT_NEAR(sigma, double(z) * z * 0.08 / 30.0, 1e-15);
    const double q = params.quantisation_m;
    const double expected = std::sqrt(sigma * sigma + q * q / 12.0);
    const Stats s = difference_stats(apply_d435_noise(clean, kF, params, 0), clean);
    std::printf("z = %.1f m: sigma formula %.3f mm, with quantisation %.3f mm, measured %.3f mm\n", double(z),
                sigma * 1e3, expected * 1e3, s.stddev * 1e3);
    EXPECT_GT(s.n, 250000);
    EXPECT_NEAR(s.stddev, expected, 0.10 * expected) << "z = " << z;
    EXPECT_NEAR(s.stddev, expected, 0.02 * expected) << "z = " << z;  // the model is tighter
    EXPECT_NEAR(s.mean, 0.0, 5 * expected / std::sqrt(double(s.n)));

    D435NoiseParams unquantised = params;
    unquantised.quantisation_m = 0;
    const Stats u = difference_stats(apply_d435_noise(clean, kF, unquantised, 0), clean);
    EXPECT_NEAR(u.stddev, sigma, 0.10 * sigma) << "z = " << z;
    EXPECT_NEAR(u.stddev, sigma, 0.02 * sigma) << "z = " << z;
  }
}

TEST(D435Noise, OutputIsQuantisedToMillimetres) {
  const DepthImage noisy = apply_d435_noise(wall(1.2345f), kF, D435NoiseParams{}, 3);
  for (float z : noisy.depth_m) {
    if (z == 0) continue;
    EXPECT_NEAR(z * 1000.0, std::round(z * 1000.0), 1e-3);
  }
}

TEST(D435Noise, SeededAndDeterministicPerFrame) {
  const DepthImage clean = wall(1.0f);
  const D435NoiseParams params;
  const DepthImage a = apply_d435_noise(clean, kF, params, 7);
  const DepthImage b = apply_d435_noise(clean, kF, params, 7);
  EXPECT_EQ(a.depth_m, b.depth_m);
  auto differing = [](const DepthImage& x, const DepthImage& y) {
    int n = 0;
    for (size_t i = 0; i < x.depth_m.size(); ++i) n += x.depth_m[i] != y.depth_m[i];
    return n;
  };
  EXPECT_GT(differing(a, apply_d435_noise(clean, kF, params, 8)), kW * kH / 2);
  D435NoiseParams other_seed = params;
  other_seed.seed = 2;
  EXPECT_GT(differing(a, apply_d435_noise(clean, kF, other_seed, 7)), kW * kH / 2);
}

// Band: pixel u is invalid when u < f·B/z − 0.5, i.e. round(f·B/z) columns.
TEST(D435Noise, LeftBandWidthIsFocalTimesBaselineOverDepth) {
  for (float z : {0.5f, 0.7f, 1.0f, 2.0f}) {
    const int expected = int(std::lround(kF * 0.05 / z));  // 60, 43, 30, 15
    const DepthImage noisy = apply_d435_noise(wall(z), kF, D435NoiseParams{}, 0);
    for (int v = 0; v < kH; v += 37) {
      for (int u = 0; u < expected + 5; ++u) {
        EXPECT_EQ(noisy.at(u, v) == 0.0f, u < expected) << "z " << z << " u " << u << " v " << v;
      }
    }
    int invalid = 0;
    for (float d : noisy.depth_m) invalid += d == 0;
    EXPECT_EQ(invalid, expected * kH);  // nothing else is invalid on a flat wall
  }
  D435NoiseParams no_band;
  no_band.left_band = false;
  for (float d : apply_d435_noise(wall(1.0f), kF, no_band, 0).depth_m) EXPECT_GT(d, 0.0f);
}

// A strip at 0.45 m (disparity 66.67 px) in front of a wall at 1 m (30 px), columns [300, 400).
// The right imager, at +x, sees past the strip's right side but not its left: the wall pixels
// u in [300 − Δd, 300), i.e. [264, 300), are hidden (their x_R = u − 30 ≥ 233.33 = x_R of
// column 300): floor(Δd) = 36 columns.
TEST(D435Noise, OcclusionShadowLiesLeftOfNearerObjects) {
  DepthImage clean = wall(1.0f);
  for (int v = 0; v < kH; ++v) {
    for (int u = 300; u < 400; ++u) clean.depth_m[size_t(v) * kW + u] = 0.45f;
  }
  D435NoiseParams params;
  params.subpixel = 0;  // exact depths, only the validity mask matters
  const DepthImage out = apply_d435_noise(clean, kF, params, 0);
  for (int v = 0; v < kH; ++v) {
    for (int u = 0; u < kW; ++u) {
      const bool band = u < 30, shadow = u >= 264 && u < 300;
      ASSERT_EQ(out.at(u, v) == 0.0f, band || shadow) << "u " << u << " v " << v;
      if (!band && !shadow) {
        ASSERT_EQ(out.at(u, v), clean.at(u, v));
      }
    }
  }
  params.shadows = false;
  params.left_band = false;
  EXPECT_EQ(apply_d435_noise(clean, kF, params, 0).depth_m, clean.depth_m);
}

// A plane slanted about the vertical axis (disparity rising 0.3 px per column) is seen by both
// imagers and gets no shadow.
TEST(D435Noise, SlantedSurfacesCastNoShadow) {
  DepthImage clean = wall(1.0f);
  for (int v = 0; v < kH; ++v) {
    for (int u = 0; u < kW; ++u) clean.depth_m[size_t(v) * kW + u] = float(30.0 / (30.0 + 0.3 * u));
  }
  D435NoiseParams params;
  params.left_band = false;
  for (float d : apply_d435_noise(clean, kF, params, 0).depth_m) EXPECT_GT(d, 0.0f);
}

/// The strip scene of OcclusionShadowLiesLeftOfNearerObjects: 0.45 m in columns [300, 400) in
/// front of a wall at 1 m.
DepthImage strip_scene() {
  DepthImage clean = wall(1.0f);
  for (int v = 0; v < kH; ++v) {
    for (int u = 300; u < 400; ++u) clean.depth_m[size_t(v) * kW + u] = 0.45f;
  }
  return clean;
}

// Flying pixels: only pixels with a 4-neighbour across a depth edge (≥ 1 px of disparity) change
// depth, each to a value between its own and the neighbour's; with probability 1 every such pixel
// that is still valid does, with 0.5 about half of them.
TEST(D435Noise, FlyingPixelsAppearOnlyAtDepthDiscontinuities) {
  const DepthImage clean = strip_scene();
  D435NoiseParams params;
  params.subpixel = 0;  // no axial noise, no rounding: a changed pixel is a flying one
  params.quantisation_m = 0;
  params.left_band = false;
  params.flying_pixel_probability = 1.0;
  const DepthImage out = apply_d435_noise(clean, kF, params, 0);
  auto at_edge = [&](int u, int v) {
    const float z = clean.at(u, v);
    const int du[4] = {-1, 1, 0, 0}, dv[4] = {0, 0, -1, 1};
    for (int n = 0; n < 4; ++n) {
      const int uu = u + du[n], vv = v + dv[n];
      if (uu < 0 || uu >= kW || vv < 0 || vv >= kH) continue;
      if (std::abs(kF * 0.05 / clean.at(uu, vv) - kF * 0.05 / z) >= params.flying_min_disparity_px) return true;
    }
    return false;
  };
  int flying = 0, edge_valid = 0;
  for (int v = 0; v < kH; ++v) {
    for (int u = 0; u < kW; ++u) {
      const float z = out.at(u, v);
      if (z == 0.0f) continue;  // the shadow
      const bool edge = at_edge(u, v);
      edge_valid += edge;
      if (z == clean.at(u, v)) continue;
      ++flying;
      ASSERT_TRUE(edge) << "a flying pixel away from a depth edge at u " << u << " v " << v;
      EXPECT_GE(z, 0.45f);
      EXPECT_LE(z, 1.0f);
    }
  }
  // The edges: column 399 / 400 (strip's right side) and column 300 (left; 299 is shadow). Almost
  // every candidate moves (t = 0 exactly would keep it, probability 2^-53).
  EXPECT_EQ(edge_valid, 3 * kH);
  EXPECT_EQ(flying, edge_valid);
  params.flying_pixel_probability = 0.5;
  const DepthImage half = apply_d435_noise(clean, kF, params, 0);
  int moved = 0;
  for (size_t i = 0; i < half.depth_m.size(); ++i) moved += half.depth_m[i] != 0 && half.depth_m[i] != clean.depth_m[i];
  const double n = edge_valid, sd = std::sqrt(n * 0.25);
  EXPECT_NEAR(moved, 0.5 * n, 5 * sd);  // binomial(n, 0.5), 5 standard deviations
}

// Shadow edges: with probability 1 exactly the valid pixels beside a shadow pixel are dropped —
// column 263 (left of the shadow [264, 300)) and column 300 (the strip's first column).
TEST(D435Noise, ShadowEdgesDropOnlyPixelsBesideAShadow) {
  const DepthImage clean = strip_scene();
  D435NoiseParams params;
  params.subpixel = 0;
  params.quantisation_m = 0;
  params.left_band = false;
  params.shadow_edge_probability = 1.0;
  const DepthImage out = apply_d435_noise(clean, kF, params, 0);
  for (int v = 0; v < kH; ++v) {
    for (int u = 0; u < kW; ++u) {
      const bool shadow = u >= 264 && u < 300, edge = u == 263 || u == 300;
      ASSERT_EQ(out.at(u, v) == 0.0f, shadow || edge) << "u " << u << " v " << v;
    }
  }
}

// The edge artefacts draw from their own stream: with them on, every pixel they leave alone has
// exactly the depth it has with them off (the axial noise is the same normal per pixel).
TEST(D435Noise, EdgeArtefactsLeaveTheAxialNoiseOfOtherPixelsUnchanged) {
  const DepthImage clean = strip_scene();
  const D435NoiseParams off;
  D435NoiseParams on = off;
  on.flying_pixel_probability = 0.5;
  on.shadow_edge_probability = 0.5;
  const DepthImage a = apply_d435_noise(clean, kF, off, 4), b = apply_d435_noise(clean, kF, on, 4);
  int differing = 0;
  for (int v = 0; v < kH; ++v) {
    for (int u = 0; u < kW; ++u) {
      if (a.at(u, v) == b.at(u, v)) continue;
      ++differing;
      EXPECT_TRUE(u == 263 || u == 300 || u == 399 || u == 400) << "u " << u << " v " << v;
    }
  }
  EXPECT_GT(differing, kH);  // both artefacts happen
  D435NoiseParams bad;
  bad.flying_pixel_probability = 1.5;
  EXPECT_THROW(apply_d435_noise(clean, kF, bad, 0), Error);
  bad = {};
  bad.shadow_edge_probability = -0.1;
  EXPECT_THROW(apply_d435_noise(clean, kF, bad, 0), Error);
  bad = {};
  bad.flying_min_disparity_px = 0;
  EXPECT_THROW(apply_d435_noise(clean, kF, bad, 0), Error);
}

TEST(D435Noise, InvalidInputStaysInvalidAndBadParametersThrow) {
  DepthImage clean = wall(1.0f);
  clean.depth_m[size_t(10) * kW + 100] = 0.0f;
  clean.depth_m[size_t(10) * kW + 101] = NAN;
  clean.depth_m[size_t(10) * kW + 102] = -1.0f;
  const DepthImage out = apply_d435_noise(clean, kF, D435NoiseParams{}, 0);
  EXPECT_EQ(out.at(100, 10), 0.0f);
  EXPECT_EQ(out.at(101, 10), 0.0f);
  EXPECT_EQ(out.at(102, 10), 0.0f);
  EXPECT_THROW(apply_d435_noise(clean, 0.0, D435NoiseParams{}, 0), Error);
  D435NoiseParams bad;
  bad.baseline_m = 0;
  EXPECT_THROW(apply_d435_noise(clean, kF, bad, 0), Error);
  bad = {};
  bad.quantisation_m = -1;
  EXPECT_THROW(apply_d435_noise(clean, kF, bad, 0), Error);
  clean.depth_m.pop_back();
  EXPECT_THROW(apply_d435_noise(clean, kF, D435NoiseParams{}, 0), Error);
}

}  // namespace
}  // namespace forcefield
