#version 450
// The self-filter (forcefield/depth_mask.h, contract in depth_mask_types.h): negate every depth
// pixel whose back-projected point lies within radius + margin of a capsule's segment. The same
// test as mask_depth_cpu (engine/src/integration/depth_mask_cpu.cpp) in float, in the same order:
// unproject, then per capsule t = clamp((p − p0)·(p1 − p0) / |p1 − p0|², 0, 1) (0 for a ball),
// e = (p − p0) − t·(p1 − p0), masked when e·e ≤ threshold², the first capsule that masks ends the
// loop. Host side: DepthMasker.
#extension GL_GOOGLE_include_directive : require
#include "depth_mask_types.h"
#include "camera.glsl"

layout(local_size_x = kMaskLocalSizeX, local_size_y = kMaskLocalSizeY, local_size_z = 1) in;

layout(set = 0, binding = kMaskBindingDepthIn, std430) readonly buffer DepthIn {
  float depth_in[];
};
layout(set = 0, binding = kMaskBindingDepthOut, std430) writeonly buffer DepthOut {
  float depth_out[];
};
layout(set = 0, binding = kMaskBindingCapsules, std430) readonly buffer Capsules {
  MaskCapsuleGpu capsules[kMaskMaxCapsules];
};
layout(set = 0, binding = kMaskBindingCount, std430) buffer Count {
  uint masked_pixels;
};
layout(push_constant, std430) uniform Push { DepthMaskPush pc; };

void main() {
  const uvec2 px = gl_GlobalInvocationID.xy;
  const uint width = pc.image.x, height = pc.image.y;
  if (px.x >= width || px.y >= height) return;
  const uint index = px.y * width + px.x;
  const float d = depth_in[index];
  float out_d = d;
  // Valid depth: finite and > 0 (NaN fails the comparison; +inf is excluded explicitly).
  if (d > 0.0 && !isinf(d)) {
    const vec3 p = ff_unproject(pc.intrinsics, vec2(px), d);
    const uint count = min(pc.image.z, kMaskMaxCapsules);
    for (uint i = 0u; i < count; ++i) {
      const vec3 p0 = capsules[i].p0_threshold.xyz;
      const float threshold = capsules[i].p0_threshold.w;
      const vec3 axis = capsules[i].p1.xyz - p0;
      const float length2 = dot(axis, axis);
      const vec3 v = p - p0;
      const float t = length2 > 0.0 ? clamp(dot(v, axis) / length2, 0.0, 1.0) : 0.0;
      const vec3 e = v - t * axis;
      if (dot(e, e) <= threshold * threshold) {
        out_d = -d;  // masked: never integrated, free up to |d| for forgetting (depth_mask.h)
        atomicAdd(masked_pixels, 1u);
        break;
      }
    }
  }
  depth_out[index] = out_d;
}
