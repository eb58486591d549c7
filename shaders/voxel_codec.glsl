// Voxel storage, one definition per layout (VoxelStorage in volume_config.h). Compiled with
// FF_VOXEL_COMPACT16 defined, a voxel is one uint: int16 tsdf/μ (low half) | binary16 weight
// (high half), bit for bit the encoding of engine/include/forcefield/voxel_codec.h; without it,
// a vec2 (tsdf_m, weight). ff_load_voxel / ff_store_voxel hide the difference from the passes.
// The includer declares the buffer `voxels` (FF_VOXEL_TYPE elements) before including this.
#ifndef FORCEFIELD_VOXEL_CODEC_GLSL
#define FORCEFIELD_VOXEL_CODEC_GLSL

#ifdef FF_VOXEL_COMPACT16
#define FF_VOXEL_TYPE uint
const float kFfSnorm16Max = 32767.0;
const float kFfMinObservedWeight = 6.103515625e-05;  // 2^-14
const float kFfMaxWeight16 = 65504.0;

uint ff_encode_weight16(float weight) {
  if (!(weight > 0.0)) return 0u;
  const uint b = floatBitsToUint(clamp(weight, kFfMinObservedWeight, kFfMaxWeight16));
  return ((b + 0x0FFFu + ((b >> 13) & 1u)) >> 13) - (112u << 10);  // round to nearest even
}
float ff_decode_weight16(uint h) {
  h &= 0xFFFFu;
  return h == 0u ? 0.0 : uintBitsToFloat((h + (112u << 10)) << 13);
}
uint ff_encode_voxel(vec2 voxel, float mu_m) {
  const uint w = ff_encode_weight16(voxel.y);
  const int q = int(roundEven(clamp(voxel.x / mu_m, -1.0, 1.0) * kFfSnorm16Max));
  return w == 0u ? 0u : ((uint(q) & 0xFFFFu) | (w << 16));
}
vec2 ff_decode_voxel(uint raw, float mu_m) {
  const int q = int(raw << 16) >> 16;  // sign-extend the low half
  return vec2(float(q) * (mu_m / kFfSnorm16Max), ff_decode_weight16(raw >> 16));
}
// A quad (4 voxels consecutive along k) is one FF_QUAD_TYPE element.
#define FF_QUAD_TYPE uvec4
#define ff_load_voxel(buf, index, mu_m) ff_decode_voxel(buf[index], mu_m)
#define ff_store_voxel(buf, index, value, mu_m) buf[index] = ff_encode_voxel(value, mu_m)
#else
#define FF_VOXEL_TYPE vec2
// A quad (4 voxels consecutive along k) is two FF_QUAD_TYPE elements.
#define FF_QUAD_TYPE vec4
#define ff_load_voxel(buf, index, mu_m) buf[index]
#define ff_store_voxel(buf, index, value, mu_m) buf[index] = (value)
#endif

#endif
