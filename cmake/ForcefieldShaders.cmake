# forcefield_compile_shader(SOURCE <file.comp> NAME <c_identifier> OUT_HEADER <var>
#                           [BASE <header_base_name>] [DEFINES <MACRO[=value]>...])
#
# BASE and DEFINES build a variant of one source (e.g. integrate.comp with FF_VOXEL_COMPACT16
# as integrate_compact.spv.h).
# Compiles a GLSL compute shader with glslangValidator into a C header in the build tree that
# holds the SPIR-V words as `const uint32_t NAME[]`. glslangValidator writes a depfile, so
# editing any #included .glsl rebuilds exactly the shaders that use it. SPIR-V never enters the
# source tree.
function(forcefield_compile_shader)
  cmake_parse_arguments(ARG "" "SOURCE;NAME;OUT_HEADER;BASE" "DEFINES" ${ARGN})
  get_filename_component(src "${ARG_SOURCE}" ABSOLUTE)
  get_filename_component(base "${ARG_SOURCE}" NAME_WE)
  if(ARG_BASE)
    set(base "${ARG_BASE}")
  endif()
  set(define_flags "")
  foreach(d ${ARG_DEFINES})
    list(APPEND define_flags "-D${d}")
  endforeach()
  set(out_dir "${CMAKE_BINARY_DIR}/generated/shaders")
  set(header "${out_dir}/${base}.spv.h")
  set(depfile "${out_dir}/${base}.spv.h.d")
  add_custom_command(
    OUTPUT "${header}"
    COMMAND ${CMAKE_COMMAND} -E make_directory "${out_dir}"
    COMMAND ${GLSLANG_VALIDATOR} --target-env vulkan1.1 -S comp --quiet
            -I${CMAKE_SOURCE_DIR}/shaders ${define_flags} --vn ${ARG_NAME}
            --depfile "${depfile}" -o "${header}" "${src}"
    DEPENDS "${src}"
    DEPFILE "${depfile}"
    COMMENT "glslangValidator ${base}"
    VERBATIM)
  set(${ARG_OUT_HEADER} "${header}" PARENT_SCOPE)
endfunction()
