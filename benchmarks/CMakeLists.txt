# Benchmarks measure; they never assert timings.
function(forcefield_add_benchmark name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE forcefield_engine forcefield_host forcefield_warnings
                        Threads::Threads)
endfunction()

# One executable per benchmarks/*.cpp.
file(GLOB FORCEFIELD_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${FORCEFIELD_BENCH_SOURCES})
  get_filename_component(name "${src}" NAME_WE)
  forcefield_add_benchmark(${name} ${src})
endforeach()

# bench_service: starts the forcefield program's service and measures it through the client library.
target_link_libraries(bench_service PRIVATE forcefield_client forcefield_io)
target_compile_definitions(bench_service PRIVATE FORCEFIELD_BINARY="$<TARGET_FILE:forcefield>"
                                                 FORCEFIELD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(bench_service forcefield)

# bench_fusion: the files of benchmarks/fusion/, one job each (fusion/main.cpp lists them); the
# peer adapters are added below when their library is found.
forcefield_add_benchmark(bench_fusion
  fusion/main.cpp
  fusion/cases.cpp
  fusion/interleaved.cpp
  fusion/machine.cpp
  fusion/options.cpp
  fusion/ours_cpu_reference.cpp
  fusion/ours_gpu.cpp
  fusion/peers.cpp
  fusion/progress.cpp
  fusion/report.cpp
  fusion/report_conventions.cpp
  fusion/report_markdown.cpp
  fusion/timing.cpp
  fusion/verification.cpp
  fusion/workload.cpp)

# bench_fusion: the fusion-throughput suite. Its peers are optional: each is compiled in only when
# its headers and library are found here (Debian: libopencv-contrib-dev, libopen3d-dev; installed by
# FORCEFIELD_WITH_PEERS=1 scripts/install-deps.sh), and the suite reports "skipped: not built"
# otherwise. -DFORCEFIELD_BENCH_KINFU=OFF / -DFORCEFIELD_BENCH_OPEN3D=OFF leave a peer out even when
# it is installed; pointing FORCEFIELD_KINFU_INCLUDE_DIR or FORCEFIELD_OPEN3D_INCLUDE_DIR at a folder
# without the headers does the same (the header is checked, not just the variable).
option(FORCEFIELD_BENCH_KINFU "bench_fusion: build the OpenCV kinfu peer when found" ON)
option(FORCEFIELD_BENCH_OPEN3D "bench_fusion: build the Open3D peers when found" ON)
if(TARGET bench_fusion)
  target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

  # OpenCV's KinectFusion TSDF volume (Debian libopencv-contrib-dev: opencv2/rgbd, libopencv_rgbd).
  set(forcefield_kinfu OFF)
  set(forcefield_kinfu_why "opencv2/rgbd/volume.hpp or libopencv_rgbd not found")
  if(FORCEFIELD_BENCH_KINFU)
    find_path(FORCEFIELD_KINFU_INCLUDE_DIR opencv2/rgbd/volume.hpp
              HINTS ${OpenCV_INCLUDE_DIRS} PATH_SUFFIXES opencv4)
    find_library(FORCEFIELD_OPENCV_RGBD_LIBRARY opencv_rgbd)
    if(FORCEFIELD_KINFU_INCLUDE_DIR AND EXISTS "${FORCEFIELD_KINFU_INCLUDE_DIR}/opencv2/rgbd/volume.hpp"
       AND FORCEFIELD_OPENCV_RGBD_LIBRARY AND EXISTS "${FORCEFIELD_OPENCV_RGBD_LIBRARY}")
      set(forcefield_kinfu ON)
    endif()
  else()
    set(forcefield_kinfu_why "FORCEFIELD_BENCH_KINFU=OFF")
  endif()
  if(forcefield_kinfu)
    message(STATUS "bench_fusion: peer opencv-kinfu enabled (${FORCEFIELD_OPENCV_RGBD_LIBRARY})")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_KINFU=1)
    target_sources(bench_fusion PRIVATE fusion/peer_kinfu.cpp)
    target_include_directories(bench_fusion SYSTEM PRIVATE ${FORCEFIELD_KINFU_INCLUDE_DIR})
    target_link_libraries(bench_fusion PRIVATE ${FORCEFIELD_OPENCV_RGBD_LIBRARY})
  else()
    message(STATUS "bench_fusion: peer opencv-kinfu not built (${forcefield_kinfu_why})")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_KINFU=0
                               FORCEFIELD_KINFU_NOT_BUILT="${forcefield_kinfu_why}")
  endif()

  # Open3D's legacy TSDF integration (Debian libopen3d-dev): UniformTSDFVolume, ScalableTSDFVolume.
  # Found by header and library rather than find_package(Open3D): its exported targets only add the
  # include dir, Eigen and fmt (both linked here already), and a partial install of them makes
  # find_package fail the whole configure.
  set(forcefield_open3d OFF)
  set(forcefield_open3d_why "open3d/pipelines/integration/UniformTSDFVolume.h or libOpen3D not found")
  if(FORCEFIELD_BENCH_OPEN3D)
    find_path(FORCEFIELD_OPEN3D_INCLUDE_DIR open3d/pipelines/integration/UniformTSDFVolume.h)
    find_library(FORCEFIELD_OPEN3D_LIBRARY NAMES Open3D)
    if(FORCEFIELD_OPEN3D_INCLUDE_DIR
       AND EXISTS "${FORCEFIELD_OPEN3D_INCLUDE_DIR}/open3d/pipelines/integration/UniformTSDFVolume.h"
       AND FORCEFIELD_OPEN3D_LIBRARY AND EXISTS "${FORCEFIELD_OPEN3D_LIBRARY}")
      set(forcefield_open3d ON)
    endif()
  else()
    set(forcefield_open3d_why "FORCEFIELD_BENCH_OPEN3D=OFF")
  endif()
  if(forcefield_open3d)
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_OPEN3D=1)
    target_sources(bench_fusion PRIVATE fusion/peer_open3d.cpp)
    target_include_directories(bench_fusion SYSTEM PRIVATE ${FORCEFIELD_OPEN3D_INCLUDE_DIR})
    target_link_libraries(bench_fusion PRIVATE ${FORCEFIELD_OPEN3D_LIBRARY})
    # Open3D's legacy integration parallelises with OpenMP (Debian's libOpen3D links libgomp): link
    # the same runtime so the suite can give Open3D the same thread count (omp_set_num_threads).
    find_package(OpenMP COMPONENTS CXX QUIET)
    if(OpenMP_CXX_FOUND)
      set(forcefield_open3d_threads "threads set with OpenMP ${OpenMP_CXX_VERSION}")
      target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_OPENMP=1)
      target_link_libraries(bench_fusion PRIVATE OpenMP::OpenMP_CXX)
    else()
      set(forcefield_open3d_threads "OpenMP not found: Open3D keeps its default thread count")
    endif()
    message(STATUS "bench_fusion: peers open3d-uniform, open3d-scalable enabled (${FORCEFIELD_OPEN3D_LIBRARY}; "
                   "${forcefield_open3d_threads})")
  else()
    message(STATUS "bench_fusion: peers open3d-uniform, open3d-scalable not built (${forcefield_open3d_why})")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_OPEN3D=0
                               FORCEFIELD_OPEN3D_NOT_BUILT="${forcefield_open3d_why}")
  endif()

  # CI smoke run: tiny sizes, few frames, validation on, no timing assertions. It lives here rather
  # than in tests/ because tests/ is configured before benchmarks/ (bench_fusion does not exist yet
  # there); enable_testing() at the top level covers this directory too.
  if(FORCEFIELD_BUILD_TESTS)
    add_test(NAME bench.smoke
             COMMAND $<TARGET_FILE:bench_fusion> --quick --out ${CMAKE_BINARY_DIR}/bench_smoke)
    set_tests_properties(bench.smoke PROPERTIES LABELS bench TIMEOUT 600
                         ENVIRONMENT "FORCEFIELD_VALIDATION=1")
  endif()
endif()
