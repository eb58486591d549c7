# Benchmarks measure; they never assert timings.
file(GLOB FORCEFIELD_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${FORCEFIELD_BENCH_SOURCES})
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE forcefield_engine forcefield_host forcefield_warnings
                        Threads::Threads)
endforeach()

# bench_fusion: the fusion-throughput suite. Its peers are optional: each is compiled in only when
# its headers (and library) are found here, and the suite reports "skipped: not built" otherwise.
if(TARGET bench_fusion)
  target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

  # OpenCV's KinectFusion TSDF volume (Debian libopencv-contrib-dev: opencv2/rgbd, libopencv_rgbd).
  find_path(FORCEFIELD_KINFU_INCLUDE_DIR opencv2/rgbd/volume.hpp
            HINTS ${OpenCV_INCLUDE_DIRS} PATH_SUFFIXES opencv4)
  find_library(FORCEFIELD_OPENCV_RGBD_LIBRARY opencv_rgbd)
  if(FORCEFIELD_KINFU_INCLUDE_DIR AND FORCEFIELD_OPENCV_RGBD_LIBRARY)
    message(STATUS "bench_fusion: peer opencv-kinfu enabled (${FORCEFIELD_OPENCV_RGBD_LIBRARY})")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_KINFU=1)
    target_include_directories(bench_fusion SYSTEM PRIVATE ${FORCEFIELD_KINFU_INCLUDE_DIR})
    target_link_libraries(bench_fusion PRIVATE ${FORCEFIELD_OPENCV_RGBD_LIBRARY})
  else()
    message(STATUS "bench_fusion: peer opencv-kinfu not built (opencv2/rgbd/volume.hpp or libopencv_rgbd not found)")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_KINFU=0)
  endif()

  # Open3D's legacy TSDF integration (Debian libopen3d-dev): UniformTSDFVolume, ScalableTSDFVolume.
  # Found by header and library rather than find_package(Open3D): its exported targets only add the
  # include dir, Eigen and fmt (both linked here already), and a partial install of them makes
  # find_package fail the whole configure.
  find_path(FORCEFIELD_OPEN3D_INCLUDE_DIR open3d/pipelines/integration/UniformTSDFVolume.h)
  find_library(FORCEFIELD_OPEN3D_LIBRARY NAMES Open3D)
  set(forcefield_open3d_link "")
  if(FORCEFIELD_OPEN3D_INCLUDE_DIR AND FORCEFIELD_OPEN3D_LIBRARY)
    set(forcefield_open3d_link ${FORCEFIELD_OPEN3D_LIBRARY})
  endif()
  if(forcefield_open3d_link)
    message(STATUS "bench_fusion: peers open3d-uniform, open3d-scalable enabled (${forcefield_open3d_link})")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_OPEN3D=1)
    target_include_directories(bench_fusion SYSTEM PRIVATE ${FORCEFIELD_OPEN3D_INCLUDE_DIR})
    target_link_libraries(bench_fusion PRIVATE ${forcefield_open3d_link})
    # Open3D parallelises with OpenMP: link it so the suite can give Open3D the same thread count.
    find_package(OpenMP COMPONENTS CXX QUIET)
    if(OpenMP_CXX_FOUND)
      target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_OPENMP=1)
      target_link_libraries(bench_fusion PRIVATE OpenMP::OpenMP_CXX)
    endif()
  else()
    message(STATUS "bench_fusion: peers open3d-uniform, open3d-scalable not built (Open3D headers or library not found)")
    target_compile_definitions(bench_fusion PRIVATE FORCEFIELD_HAVE_OPEN3D=0)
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
