cmake_minimum_required(VERSION 3.25)
project(forcefield VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()
# RelWithDebInfo (the default, and what scripts/run builds) optimises as Release does, -O3 rather
# than CMake's -O2: the host force path's vectorised gather (engine/src/forces/evaluator.h) runs
# ≈ 3× faster at -O3 (bench_query, 16 points, n = 15: median 250 µs at -O2, 85 µs at -O3 on the
# 2-vCPU development VM). Floating-point results are the same (no fast-math at either level).
string(REPLACE "-O2" "-O3" CMAKE_CXX_FLAGS_RELWITHDEBINFO "${CMAKE_CXX_FLAGS_RELWITHDEBINFO}")
# Its debug information is line tables (-g1: every frame of a backtrace, a crash or a sanitizer
# report has its function, file and line), not -g's full variable and type information, most of
# which -O3 optimises away anyway: the build takes about 40 % less time (host/control/impedance.cpp
# on the 2-vCPU VM: 58 s at -O3 -g, 34 s at -O3 -g1, the same as with no debug information).
# -DFORCEFIELD_FULL_DEBUG_INFO=ON restores -g (for stepping through an optimised build in gdb).
option(FORCEFIELD_FULL_DEBUG_INFO "RelWithDebInfo with -g (full debug information) rather than -g1" OFF)
if(NOT FORCEFIELD_FULL_DEBUG_INFO)
  string(REGEX REPLACE "(^| )-g( |$)" "\\1-g1\\2" CMAKE_CXX_FLAGS_RELWITHDEBINFO "${CMAKE_CXX_FLAGS_RELWITHDEBINFO}")
endif()

option(FORCEFIELD_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# ThreadSanitizer: the build of the concurrency tests (scripts/run test-tsan: labels client,
# service and the engine's threading tests).
option(FORCEFIELD_TSAN "Build with ThreadSanitizer" OFF)
option(FORCEFIELD_BUILD_TESTS "Build the test suite" ON)
option(FORCEFIELD_BUILD_BENCHMARKS "Build the benchmarks" ON)
# libFuzzer targets of every decoder a peer can reach (fuzz/); clang only, e.g.
#   cmake -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DFORCEFIELD_BUILD_FUZZERS=ON -DFORCEFIELD_BUILD_TESTS=OFF
#         -DFORCEFIELD_BUILD_BENCHMARKS=OFF && cmake --build build-fuzz --target forcefield_fuzzers
option(FORCEFIELD_BUILD_FUZZERS "Build the libFuzzer targets (clang only)" OFF)
# The Python module `forcefield` (python/module, docs/python.md). Off by default in the sanitizer
# and fuzz builds: an instrumented extension needs the sanitizer runtime preloaded into Python.
set(FORCEFIELD_PYTHON_DEFAULT ON)
if(FORCEFIELD_SANITIZE OR FORCEFIELD_TSAN OR FORCEFIELD_BUILD_FUZZERS)
  set(FORCEFIELD_PYTHON_DEFAULT OFF)
endif()
option(FORCEFIELD_BUILD_PYTHON "Build the Python module (pybind11)" ${FORCEFIELD_PYTHON_DEFAULT})
if(FORCEFIELD_BUILD_PYTHON)
  # The module is a shared object that links the static engine libraries, so they are compiled as
  # position-independent code (-fPIC rather than Debian's default -fPIE; the same speed on x86-64
  # and AArch64 for code that makes no calls across shared objects).
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(ForcefieldWarnings)
include(ForcefieldShaders)

find_package(Vulkan REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
# OpenCV: the Debian -dev packages of the three modules we use ship no CMake config (only the
# libopencv-dev meta-package does, which pulls in every module), so find them directly.
find_path(OpenCV_INCLUDE_DIRS opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
set(OpenCV_LIBS "")
foreach(module core imgproc imgcodecs)
  find_library(OpenCV_${module}_LIBRARY opencv_${module} REQUIRED)
  list(APPEND OpenCV_LIBS ${OpenCV_${module}_LIBRARY})
endforeach()
find_package(nlohmann_json 3.10 REQUIRED)
# CLI11 (Debian libcli11-dev 2.1.2, header-only): the command line's option parser.
find_package(CLI11 2.1 CONFIG REQUIRED)
find_package(Threads REQUIRED)
# ZeroMQ through cppzmq (Debian cppzmq-dev, libzmq3-dev): the service's ingest and control planes.
find_package(cppzmq 4.7 CONFIG REQUIRED)
find_package(ZLIB REQUIRED)

find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)

if(FORCEFIELD_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FORCEFIELD_BUILD_FUZZERS needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage instrumentation and ASan + UBSan for every library the fuzz targets link.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(shaders)
add_subdirectory(engine)
add_subdirectory(host)
add_subdirectory(python/module)  # the module's C++ core always; the module itself with FORCEFIELD_BUILD_PYTHON

if(FORCEFIELD_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FORCEFIELD_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(FORCEFIELD_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
