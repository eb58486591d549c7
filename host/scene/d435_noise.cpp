#include "scene/d435_noise.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "forcefield/error.h"

namespace forcefield {
namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Standard normals by the Box–Muller transform, two per pair of 53-bit uniforms.
class NormalStream {
 public:
  explicit NormalStream(uint64_t seed) : engine_(seed) {}
  double next() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    constexpr double kScale = 1.0 / 9007199254740992.0;          // 2^-53
    const double u1 = (double(engine_() >> 11) + 1.0) * kScale;  // (0, 1]
    const double u2 = double(engine_() >> 11) * kScale;          // [0, 1)
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double phi = 2.0 * std::numbers::pi * u2;
    spare_ = r * std::sin(phi);
    has_spare_ = true;
    return r * std::cos(phi);
  }

 private:
  std::mt19937_64 engine_;
  double spare_ = 0;
  bool has_spare_ = false;
};

bool valid_depth(float z) { return std::isfinite(z) && z > 0; }

}  // namespace

double d435_depth_sigma_m(double z_m, double f_px, const D435NoiseParams& params) {
  return z_m * z_m * params.subpixel / (f_px * params.baseline_m);
}

DepthImage apply_d435_noise(const DepthImage& clean, double f_px, const D435NoiseParams& params, uint64_t frame_index) {
  auto fail = [](const char* what) { throw Error(ErrorCode::kInvalidArgument, what); };
  if (!std::isfinite(f_px) || f_px <= 0) fail("apply_d435_noise: f_px must be finite and > 0");
  if (!std::isfinite(params.baseline_m) || params.baseline_m <= 0) {
    fail("apply_d435_noise: baseline_m must be finite and > 0");
  }
  if (!std::isfinite(params.subpixel) || params.subpixel < 0) {
    fail("apply_d435_noise: subpixel must be finite and >= 0");
  }
  if (!std::isfinite(params.quantisation_m) || params.quantisation_m < 0) {
    fail("apply_d435_noise: quantisation_m must be finite and >= 0");
  }
  auto probability = [](double p) { return std::isfinite(p) && p >= 0 && p <= 1; };
  if (!probability(params.shadow_edge_probability)) {
    fail("apply_d435_noise: shadow_edge_probability must be in [0, 1]");
  }
  if (!probability(params.flying_pixel_probability)) {
    fail("apply_d435_noise: flying_pixel_probability must be in [0, 1]");
  }
  if (!std::isfinite(params.flying_min_disparity_px) || params.flying_min_disparity_px <= 0) {
    fail("apply_d435_noise: flying_min_disparity_px must be finite and > 0");
  }
  if (clean.width < 0 || clean.height < 0 ||
      clean.depth_m.size() != static_cast<size_t>(clean.width) * static_cast<size_t>(clean.height)) {
    fail("apply_d435_noise: depth buffer size does not match width*height");
  }

  const int W = clean.width, H = clean.height;
  const double fB = f_px * params.baseline_m;
  DepthImage out = clean;
  std::vector<uint8_t> shadow(clean.depth_m.size(), 0);  // invalidated by the band or a shadow
  std::vector<bool> invalid(static_cast<size_t>(W));
  for (int v = 0; v < H; ++v) {
    const float* row = clean.depth_m.data() + static_cast<size_t>(v) * W;
    // Stereo visibility in the right imager, from the clean depth (see the header).
    double min_x_right = std::numeric_limits<double>::infinity();  // min x_R over u' > u
    for (int u = W - 1; u >= 0; --u) {
      const float z = row[u];
      if (!valid_depth(z)) {
        invalid[u] = true;
        continue;
      }
      const double x_right = u - fB / z;
      const bool hidden = params.shadows && min_x_right <= x_right;
      invalid[u] = (params.left_band && x_right < -0.5) || hidden;
      if (hidden) shadow[static_cast<size_t>(v) * W + u] = 1;
      min_x_right = std::min(min_x_right, x_right);
    }
    for (int u = 0; u < W; ++u) {
      if (invalid[u]) out.depth_m[static_cast<size_t>(v) * W + u] = 0.0f;
    }
  }

  // Edge artefacts, decided on the clean depth, drawn from their own stream.
  if (params.shadow_edge_probability > 0 || params.flying_pixel_probability > 0) {
    std::mt19937_64 uniforms(splitmix64(splitmix64(params.seed) ^ splitmix64(frame_index) ^ 0x5EDCE11Aull));
    auto uniform = [&uniforms] { return double(uniforms() >> 11) * (1.0 / 9007199254740992.0); };  // [0, 1)
    const std::vector<float> after_shadows = out.depth_m;
    for (int v = 0; v < H; ++v) {
      for (int u = 0; u < W; ++u) {
        const size_t i = static_cast<size_t>(v) * W + u;
        if (after_shadows[i] == 0.0f) continue;
        if (params.shadow_edge_probability > 0) {
          const bool beside_shadow = (u > 0 && shadow[i - 1]) || (u + 1 < W && shadow[i + 1]);
          if (beside_shadow && uniform() < params.shadow_edge_probability) {
            out.depth_m[i] = 0.0f;
            continue;
          }
        }
        if (params.flying_pixel_probability > 0) {
          const float z = clean.depth_m[i];
          float z_far = z;
          double jump_px = 0;
          const int du[4] = {-1, 1, 0, 0}, dv[4] = {0, 0, -1, 1};
          for (int n = 0; n < 4; ++n) {
            const int uu = u + du[n], vv = v + dv[n];
            if (uu < 0 || uu >= W || vv < 0 || vv >= H) continue;
            const float zn = clean.depth_m[static_cast<size_t>(vv) * W + uu];
            if (!valid_depth(zn)) continue;
            const double jump = std::abs(fB / zn - fB / z);  // disparity difference, pixels
            if (jump > jump_px) {
              jump_px = jump;
              z_far = zn;
            }
          }
          if (jump_px >= params.flying_min_disparity_px && uniform() < params.flying_pixel_probability) {
            out.depth_m[i] = static_cast<float>(z + uniform() * (double(z_far) - double(z)));
          }
        }
      }
    }
  }

  NormalStream normals(splitmix64(params.seed ^ splitmix64(frame_index)));
  for (float& z : out.depth_m) {
    const double n = normals.next();
    if (z == 0.0f) continue;
    double noisy = z + d435_depth_sigma_m(z, f_px, params) * n;
    if (params.quantisation_m > 0) noisy = std::round(noisy / params.quantisation_m) * params.quantisation_m;
    z = noisy > 0 ? static_cast<float>(noisy) : 0.0f;
  }
  return out;
}

}  // namespace forcefield
