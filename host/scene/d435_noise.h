#pragma once
// A simple Intel RealSense D435 depth-noise model for synthetic depth images.
//
// Geometry: depth is referenced to the LEFT imager; the right imager sits at +baseline_m along
// camera x. A point seen at left column u with z-depth z has disparity d = f·B/z and appears in
// the right image at column x_R = u − d. Per row, on the CLEAN depth:
//  * left band: the pixel is invalid when x_R < −0.5, i.e. the point falls left of the right
//    image (u < f·B/z − 0.5). Each pixel uses its own depth, so on a wall at depth z the band is
//    round(f·B/z) columns wide (ceil(f·B/z − 0.5)).
//  * occlusion shadows: the pixel is invalid when some valid pixel u' > u (to its RIGHT in the
//    left image) has x_R(u') ≤ x_R(u), i.e. a surface lands on or left of it in the right image;
//    that surface is nearer (it has the larger disparity) and hides it from the right imager
//    (the ordering constraint). Shadows therefore fall on the background immediately to the
//    LEFT of nearer objects, floor(Δd) pixels wide for a disparity jump Δd, as in real D435
//    left-referenced depth. Surfaces not grazing the right
//    imager's rays keep x_R strictly increasing along a row and get no shadow. Simplification: the rule treats
//    everything right of x_R(u') as hidden, so an occluder narrower (in pixels) than its disparity jump over the
//    background casts a shadow up to the jump wide, adjacent to it, where the true shadow would be only as wide as the
//    occluder and detached from it.
// Edge artefacts (off unless their probabilities are > 0; the demo's scene turns them on):
//  * shadow edges: a valid pixel next to (left or right of) a shadow pixel becomes invalid with
//    probability shadow_edge_probability: the matching window there straddles the occluded
//    region, the correlation is poor, and the camera's own confidence filters drop it.
//  * flying pixels: a valid pixel with a 4-neighbour (valid in the clean depth) whose disparity
//    differs by ≥ flying_min_disparity_px is a depth-edge pixel; with probability
//    flying_pixel_probability it takes a depth between its own and that neighbour's (the one
//    differing most), z + t·(z_n − z), t ~ U(0, 1): a mixed pixel whose matching window covers
//    both surfaces. Flying pixels therefore appear only at depth discontinuities. Both artefacts
//    are the edge behaviour Intel describes for block-matching stereo in its D400 tuning
//    whitepaper (Grunnet-Jepsen et al., "Best-Known-Methods for Tuning Intel RealSense D400
//    Depth Cameras for Best Performance", 2018: edge fattening and "flying pixels" at object
//    rims, removed in part by the confidence/texture thresholds); the probabilities are our
//    choice, not measured (docs/validation.md).
// Then every surviving pixel gets z + σ_z·N(0, 1) with σ_z = z²·subpixel/(f·B) (Intel's
// stereo depth RMS error; a standard deviation), is rounded to a multiple of quantisation_m, and
// becomes 0 (invalid) if the result is ≤ 0. Clean pixels that are 0, negative or non-finite stay
// 0. The emitter's own shadow is not modelled.

#include <cstdint>

#include "forcefield/camera.h"

namespace forcefield {

struct D435NoiseParams {
  double subpixel = 0.08;    // stereo matching subpixel accuracy (pixels, RMS)
  double baseline_m = 0.05;  // left–right imager distance
  uint64_t seed = 1;
  double quantisation_m = 0.001;  // depth step after noise; 0 = no quantisation
  bool left_band = true;
  bool shadows = true;
  double shadow_edge_probability = 0.0;   // [0, 1]: a pixel beside a shadow is dropped
  double flying_pixel_probability = 0.0;  // [0, 1]: a depth-edge pixel gets a mixed depth
  double flying_min_disparity_px = 1.0;   // > 0: the disparity jump that makes a depth edge
};

/// σ_z = z²·subpixel/(f_px·baseline_m) in metres.
double d435_depth_sigma_m(double z_m, double f_px, const D435NoiseParams& params);

/// Applies the model above. The random stream is std::mt19937_64 seeded with a SplitMix64 mix
/// of (seed, frame_index) and turned into normals by our own Box–Muller transform: one normal
/// per pixel in row-major order whether or not the pixel is valid, so results are reproducible
/// across standard libraries (up to libm rounding of log/sqrt/cos) and a pixel's noise does not
/// depend on the validity of others. The edge artefacts draw from a second stream (seeded from
/// the same pair), only where a pixel is a candidate, so they leave the normals unchanged.
/// Throws Error{kInvalidArgument} for f_px ≤ 0, baseline_m ≤ 0, subpixel < 0, quantisation_m < 0,
/// a probability outside [0, 1], flying_min_disparity_px ≤ 0 (or any non-finite) or a depth
/// buffer whose size is not width·height.
DepthImage apply_d435_noise(const DepthImage& clean, double f_px, const D435NoiseParams& params, uint64_t frame_index);

}  // namespace forcefield
