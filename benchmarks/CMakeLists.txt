# Benchmarks measure; they never assert timings.
file(GLOB FORCEFIELD_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${FORCEFIELD_BENCH_SOURCES})
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE forcefield_engine forcefield_host forcefield_warnings
                        Threads::Threads)
endforeach()
