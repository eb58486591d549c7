// The pinhole camera model of engine/include/forcefield/camera.h in float, for the shaders
// (frames and pixel conventions as there: C = camera, x right, y down, z forward; pixel centres
// at integer coordinates). Each function keeps the operation order its C++ twin uses, so that a
// change here is a change there: project() ↔ ff_project, nearest_pixel() ↔ ff_nearest_pixel.
// K = (fx, fy, cx, cy) in pixels.
#ifndef FORCEFIELD_CAMERA_GLSL
#define FORCEFIELD_CAMERA_GLSL

// World → camera: T_C_W's rows given as a mat3x4's columns (p_C = (p_W, 1) · T_C_W).
vec3 ff_world_to_camera(mat3x4 T_C_W, vec3 p_W) { return vec4(p_W, 1.0) * T_C_W; }

// Camera → continuous pixel coordinates (z > 0): u = fx·x/z + cx, v = fy·y/z + cy.
vec2 ff_project(vec4 K, vec3 p_C) { return vec2(K.x * p_C.x / p_C.z + K.z, K.y * p_C.y / p_C.z + K.w); }

// The same with 1/z already computed (integrate.comp needs it for the ray length too, and a
// multiply is cheaper than a second division): u = fx·x·(1/z) + cx.
vec2 ff_project_inv_z(vec4 K, vec3 p_C, float inv_z) { return vec2(K.x * p_C.x * inv_z + K.z, K.y * p_C.y * inv_z + K.w); }

// Camera point at depth z (metres) through pixel (u, v): ((u − cx)/fx·z, (v − cy)/fy·z, z).
vec3 ff_unproject(vec4 K, vec2 uv, float z_m) { return vec3((uv.x - K.z) / K.x * z_m, (uv.y - K.w) / K.y * z_m, z_m); }

// Nearest pixel of uv in a size.x × size.y image, or false outside it (−0.5 ≤ u < width − 0.5,
// likewise v). uint(x + 0.5) is floor(x + 0.5) here, as x + 0.5 ≥ 0.
bool ff_nearest_pixel(vec2 uv, uvec2 size, out uvec2 px) {
  px = uvec2(0u);
  if (!(uv.x >= -0.5 && uv.x < float(size.x) - 0.5 && uv.y >= -0.5 && uv.y < float(size.y) - 0.5)) return false;
  px = uvec2(uint(uv.x + 0.5), uint(uv.y + 0.5));
  return true;
}

#endif
