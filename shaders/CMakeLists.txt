# Every *.comp here becomes build/generated/shaders/<name>.spv.h holding `<name>_spv[]`; integrate
# and force also get a <name>_compact variant, integrate an <name>_int64 one.
add_library(forcefield_shaders INTERFACE)
file(GLOB FORCEFIELD_COMPUTE_SHADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.comp)
set(FORCEFIELD_SHADER_HEADERS "")
foreach(shader ${FORCEFIELD_COMPUTE_SHADERS})
  get_filename_component(base "${shader}" NAME_WE)
  forcefield_compile_shader(SOURCE "${shader}" NAME "${base}_spv" OUT_HEADER header)
  list(APPEND FORCEFIELD_SHADER_HEADERS "${header}")
endforeach()
# Compact-storage variants (VoxelStorage::kCompact16, voxel_codec.glsl).
foreach(base integrate force)
  forcefield_compile_shader(SOURCE "${CMAKE_CURRENT_SOURCE_DIR}/${base}.comp" NAME "${base}_compact_spv"
                            BASE "${base}_compact" DEFINES FF_VOXEL_COMPACT16 OUT_HEADER header)
  list(APPEND FORCEFIELD_SHADER_HEADERS "${header}")
endforeach()
# integrate.comp's float32 variant that moves a voxel quad as one 64-bit u64vec4 (shaderInt64).
forcefield_compile_shader(SOURCE "${CMAKE_CURRENT_SOURCE_DIR}/integrate.comp" NAME "integrate_int64_spv"
                          BASE "integrate_int64" DEFINES FF_QUAD_INT64 OUT_HEADER header)
list(APPEND FORCEFIELD_SHADER_HEADERS "${header}")
# The std430 layout glslang gives each pass's blocks, as C++ constants that
# engine/src/gpu/layout_check.cpp (depth_masker.cpp for depth_mask) asserts the structs against (the GLSL side of the
# contract; the C++ side is the offsetof lists in shared_types.h).
file(GLOB FORCEFIELD_SHADER_INCLUDES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.glsl
     ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
foreach(base integrate cull force depth_mask)
  set(layout_header "${CMAKE_BINARY_DIR}/generated/layout/${base}_layout.h")
  add_custom_command(
    OUTPUT "${layout_header}"
    COMMAND ${CMAKE_COMMAND} -DGLSLANG=${GLSLANG_VALIDATOR} -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/${base}.comp
            -DINCLUDE_DIR=${CMAKE_CURRENT_SOURCE_DIR} -DOUTPUT=${layout_header} -DPREFIX=k_${base}
            -DWORK_DIR=${CMAKE_BINARY_DIR}/generated/layout/work -P ${PROJECT_SOURCE_DIR}/cmake/ForcefieldReflectLayout.cmake
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${base}.comp ${FORCEFIELD_SHADER_INCLUDES}
            ${PROJECT_SOURCE_DIR}/cmake/ForcefieldReflectLayout.cmake
    COMMENT "glslangValidator -q ${base} (std430 layout for the C++ contract check)"
    VERBATIM)
  list(APPEND FORCEFIELD_SHADER_HEADERS "${layout_header}")
endforeach()
add_custom_target(forcefield_shader_headers DEPENDS ${FORCEFIELD_SHADER_HEADERS})
add_dependencies(forcefield_shaders forcefield_shader_headers)
target_include_directories(forcefield_shaders INTERFACE ${CMAKE_BINARY_DIR}/generated
                           ${CMAKE_CURRENT_SOURCE_DIR})
