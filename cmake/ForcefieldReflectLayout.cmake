# Run as a script (cmake -P) at build time: asks glslangValidator for the reflection of one
# compute shader (-q: the offset of every block member the shader uses, the size of every block)
# and writes a C++ header of constants, one per line of that reflection:
#   <PREFIX>_pc_<member>_offset   push-constant member offsets   (from "pc.<member>: offset N")
#   <PREFIX>_<Block>_size         block sizes in bytes            (from "<Block>: ... size N")
#   <PREFIX>_<inst>_<member>_offset buffer-block member offsets   (from "<inst>.<member>: offset N")
# engine/src/gpu/layout_check.cpp static_asserts the C++ structs of shaders/shared_types.h
# against these, so a member present on one side only fails the build on either side.
# Inputs: GLSLANG, SOURCE, INCLUDE_DIR, OUTPUT, PREFIX, WORK_DIR.
cmake_minimum_required(VERSION 3.20)
file(MAKE_DIRECTORY "${WORK_DIR}")
execute_process(
  COMMAND "${GLSLANG}" --target-env vulkan1.1 -S comp -I${INCLUDE_DIR} -l -q "${SOURCE}"
  WORKING_DIRECTORY "${WORK_DIR}"
  OUTPUT_VARIABLE reflection
  ERROR_VARIABLE errors
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "glslangValidator reflection of ${SOURCE} failed (${rc}):\n${reflection}${errors}")
endif()
set(text "// Generated at build time by cmake/ForcefieldReflectLayout.cmake from glslangValidator -q\n")
string(APPEND text "// of ${SOURCE}. Do not edit.\n#pragma once\n#include <cstdint>\n\n")
string(REPLACE "\n" ";" lines "${reflection}")
set(seen "")
foreach(line IN LISTS lines)
  # Members of blocks: "<instance>.<member>: offset N, ..." (array elements "[0]" are skipped).
  if(line MATCHES "^([A-Za-z_][A-Za-z0-9_]*)\\.([A-Za-z_][A-Za-z0-9_]*): offset ([0-9]+),")
    set(name "${PREFIX}_${CMAKE_MATCH_1}_${CMAKE_MATCH_2}_offset")
    set(value "${CMAKE_MATCH_3}")
  # Blocks: "<Block>: offset -1, type ffffffff, size N, ..." (arrays of blocks "[i]" skipped).
  elseif(line MATCHES "^([A-Za-z_][A-Za-z0-9_]*): offset -1, type ffffffff, size ([0-9]+),")
    set(name "${PREFIX}_${CMAKE_MATCH_1}_size")
    set(value "${CMAKE_MATCH_2}")
  else()
    continue()
  endif()
  if(NOT name IN_LIST seen)
    list(APPEND seen "${name}")
    string(APPEND text "inline constexpr uint32_t ${name} = ${value};\n")
  endif()
endforeach()
file(WRITE "${OUTPUT}" "${text}")
