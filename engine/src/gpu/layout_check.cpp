// The GLSL half of the GLSL↔C++ contract, checked by the compiler. shaders/shared_types.h is one
// text read by both languages, and its offsetof lists pin the C++ layout; this file pins the GLSL
// one: every constant below comes from glslangValidator's reflection of the shader itself
// (build/generated/layout/*_layout.h, cmake/ForcefieldReflectLayout.cmake), so a member added,
// removed or retyped on the GLSL side only (an #ifndef __cplusplus) fails to build here.
// Reflection lists the members a shader uses and the full size of each block; every member of
// these structs is used, and a member the shader does not use still changes the block size.
#include <cstddef>

#include "layout/cull_layout.h"
#include "layout/force_layout.h"
#include "layout/integrate_layout.h"
#include "shared_types.h"

namespace forcefield::gpu {

#define FF_SAME_OFFSET(Struct, shader, member)                             \
  static_assert(offsetof(Struct, member) == shader##_pc_##member##_offset, \
                #Struct "::" #member " offset differs from GLSL")

FF_SAME_OFFSET(IntegratePush, k_integrate, T_C_W_row0);
FF_SAME_OFFSET(IntegratePush, k_integrate, T_C_W_row1);
FF_SAME_OFFSET(IntegratePush, k_integrate, T_C_W_row2);
FF_SAME_OFFSET(IntegratePush, k_integrate, intrinsics);
FF_SAME_OFFSET(IntegratePush, k_integrate, min_corner_voxel);
FF_SAME_OFFSET(IntegratePush, k_integrate, dims_first_i);
FF_SAME_OFFSET(IntegratePush, k_integrate, image_planes_merge);
FF_SAME_OFFSET(IntegratePush, k_integrate, params);
static_assert(sizeof(IntegratePush) == k_integrate_Push_size, "IntegratePush size differs from integrate.comp's block");

FF_SAME_OFFSET(CullPush, k_cull, T_C_W_row0);
FF_SAME_OFFSET(CullPush, k_cull, T_C_W_row1);
FF_SAME_OFFSET(CullPush, k_cull, T_C_W_row2);
FF_SAME_OFFSET(CullPush, k_cull, intrinsics);
FF_SAME_OFFSET(CullPush, k_cull, min_corner_voxel);
FF_SAME_OFFSET(CullPush, k_cull, dims_levels);
FF_SAME_OFFSET(CullPush, k_cull, image);
FF_SAME_OFFSET(CullPush, k_cull, params);
static_assert(sizeof(CullPush) == k_cull_Push_size, "CullPush size differs from cull.comp's block");

FF_SAME_OFFSET(ForcePush, k_force, min_corner_voxel);
FF_SAME_OFFSET(ForcePush, k_force, dims_planes);
FF_SAME_OFFSET(ForcePush, k_force, n_step_count_cells);
FF_SAME_OFFSET(ForcePush, k_force, clamp_distance_fill_truncated);
FF_SAME_OFFSET(ForcePush, k_force, params);
FF_SAME_OFFSET(ForcePush, k_force, codec);
static_assert(sizeof(ForcePush) == k_force_Push_size, "ForcePush size differs from force.comp's block");

static_assert(offsetof(ForceResultGpu, force_d) == k_force_results_force_d_offset, "ForceResultGpu::force_d");
static_assert(offsetof(ForceResultGpu, gradient_fraction) == k_force_results_gradient_fraction_offset,
              "ForceResultGpu::gradient_fraction offset differs from GLSL");
static_assert(offsetof(ForceResultGpu, status_filled_count) == k_force_results_status_filled_count_offset,
              "ForceResultGpu::status_filled_count offset differs from GLSL");
static_assert(sizeof(ForceResultGpu) == k_force_Results_size, "ForceResultGpu size differs from force.comp's Results");

#undef FF_SAME_OFFSET

}  // namespace forcefield::gpu
