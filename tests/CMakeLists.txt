find_package(GTest REQUIRED)
include(GoogleTest)

# One executable per area; tests/<area>/*.cpp are globbed so new test files need no edit here.
# test_core: CPU integration math; test_forces: CPU force reference; test_dataset: file
# formats; test_scene: analytic scenes and rendering (none of these use Vulkan). test_engine: Vulkan on
# the chosen device (lavapipe in CI) with the Khronos validation layer on.
function(forcefield_test_area area)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(test_${area} ${sources} ${CMAKE_CURRENT_SOURCE_DIR}/support/test_main.cpp)
  target_include_directories(test_${area} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  # The source tree for tests that read committed files (host/scenes/): __FILE__ is relative to
  # the build directory when ccache's base_dir rewrites the compile command, and ctest runs the
  # tests elsewhere.
  target_compile_definitions(test_${area} PRIVATE FORCEFIELD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(test_${area} PRIVATE ${ARGN} GTest::gtest forcefield_warnings
                        Threads::Threads)
  gtest_discover_tests(test_${area} DISCOVERY_TIMEOUT 60
                       PROPERTIES LABELS ${area} ENVIRONMENT "FORCEFIELD_TEST=1")
endfunction()

forcefield_test_area(core forcefield_core)
forcefield_test_area(forces forcefield_forces forcefield_core)
forcefield_test_area(dataset forcefield_io forcefield_util forcefield_core)
forcefield_test_area(scene forcefield_scene forcefield_core)
forcefield_test_area(figures forcefield_figures forcefield_scene forcefield_core)
forcefield_test_area(engine forcefield_engine forcefield_host forcefield_core)
# The engine's threading rules and its submit/poll ring (Vulkan): their own executable so that the
# ThreadSanitizer build (scripts/run test-tsan) builds and runs them without the rest of
# test_engine. Label engine_threading, matched by ctest -L engine.
forcefield_test_area(engine_threading forcefield_engine forcefield_host forcefield_python_volume forcefield_core)
# Steady-state allocations of the real-time paths: a replaced operator new counts them, so they
# run in their own executable (label engine_alloc, matched by ctest -L engine).
forcefield_test_area(engine_alloc forcefield_engine forcefield_host forcefield_core)
# Longer tests at the paper's full scale (512³), labelled apart: ctest -L engine_long / -LE engine_long.
forcefield_test_area(engine_long forcefield_engine forcefield_host forcefield_core)
forcefield_test_area(control forcefield_control forcefield_core)
# Closed-loop simulation on a fused scene (Vulkan, like test_engine).
forcefield_test_area(simulate forcefield_control forcefield_engine forcefield_host forcefield_core)
forcefield_test_area(demo forcefield_demo forcefield_engine forcefield_host forcefield_core)
# The service's wire formats (no Vulkan, no engine).
forcefield_test_area(protocol forcefield_protocol forcefield_core)
# The service's client library (host/client: endpoints, the real-time segment, its seqlock, the
# ZeroMQ client; no Vulkan): layout, concurrency across threads and processes, wake-up, refusals.
forcefield_test_area(client forcefield_client forcefield_core)
# The service end to end: `forcefield serve` run as a separate process, fed and queried through the
# C++ client (host/client); faults and bad input. Needs the forcefield program and lavapipe.
forcefield_test_area(service forcefield_client forcefield_io forcefield_forces forcefield_core)
target_compile_definitions(test_service PRIVATE FORCEFIELD_BINARY="$<TARGET_FILE:forcefield>")
add_dependencies(test_service forcefield)

# The command line's strict option parsing (host/cli/option_types.h): property tests, no Vulkan.
forcefield_test_area(cli forcefield_cli_options forcefield_core)

# Tests of the program itself, run by bash with the system python3 (NumPy, Open3D) and the Khronos
# validation layer on: forcefield_program_test(<label> <name> <script>).
find_program(FORCEFIELD_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
function(forcefield_program_test label name script)
  add_test(NAME ${label}.${name} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${script} $<TARGET_FILE:forcefield>)
  set_tests_properties(${label}.${name} PROPERTIES LABELS ${label}
                       ENVIRONMENT "PATH=/usr/bin:$ENV{PATH};FORCEFIELD_VALIDATION=1")
endfunction()
# End to end: demo → fuse → query → NumPy.
forcefield_program_test(cli end_to_end cli/test_cli.sh)
# Every bad option value is an error naming the option, exit status in [1, 127], and leaves an
# existing output folder byte-identical.
forcefield_program_test(cli options cli/test_cli_options.sh)
# Outputs written atomically and volumes that must belong together (issue 13).
forcefield_program_test(cli outputs cli/test_cli_outputs.sh)
# Input files: bad points, dataset paths, poses, camera overrides, scenes.
forcefield_program_test(cli inputs cli/test_cli_inputs.sh)
# Several cameras into one volume (fuse --dataset A --dataset B) and forgetting's options (issue 15).
forcefield_program_test(cli multicam cli/test_cli_multicam.sh)
# The robot's own body: render --robot, fuse --robot (docs/self_filter.md).
forcefield_program_test(cli robot cli/test_cli_robot.sh)
# forcefield client without a service: the clear "no service answers" error, argument errors.
forcefield_program_test(client cli client/test_cli_client.sh)
# Peer cross-check with Open3D's TSDF volume (Debian python3-open3d), average merging.
forcefield_program_test(peers open3d_average peers/test_open3d.sh)

# The Python client (python/forcefield_client, docs/python_client.md): pure Python with Debian's
# python3-numpy, python3-zmq and python3-pytest; needs neither a build nor a running service (the
# service's side of each plane is played by the tests). No byte code or pytest cache is written
# into the source tree.
add_test(NAME python_client.unit
         COMMAND ${FORCEFIELD_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python_client)
set_tests_properties(python_client.unit PROPERTIES LABELS python_client TIMEOUT 300
                     ENVIRONMENT "PYTHONPATH=${CMAKE_SOURCE_DIR}/python;PYTHONDONTWRITEBYTECODE=1")

# The service end to end through the Python client (a separate `forcefield serve` process).
add_test(NAME service.python_client_e2e
         COMMAND ${FORCEFIELD_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python_service)
set_tests_properties(service.python_client_e2e PROPERTIES LABELS service TIMEOUT 600
                     ENVIRONMENT "PYTHONPATH=${CMAKE_SOURCE_DIR}/python;PYTHONDONTWRITEBYTECODE=1;FORCEFIELD_BINARY=$<TARGET_FILE:forcefield>")

# The Python module (python/module, docs/python.md) against the program: pytest with Debian's
# python3-pytest, python3-numpy, python3-open3d, python3-matplotlib, python3-pil; validation on
# in every engine. Only where the module is built (not in the sanitizer builds).
if(FORCEFIELD_BUILD_PYTHON)
  add_test(NAME python_module.pytest
           COMMAND ${FORCEFIELD_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python_module)
  set_tests_properties(python_module.pytest PROPERTIES LABELS python_module TIMEOUT 900
                       ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1;FORCEFIELD_BINARY=$<TARGET_FILE:forcefield>;FORCEFIELD_SOURCE_DIR=${CMAKE_SOURCE_DIR};FORCEFIELD_BUILD_DIR=${CMAKE_BINARY_DIR}")
endif()

