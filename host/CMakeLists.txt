# Host-side libraries (no Vulkan): dataset readers/writers and the analytic scene renderer.
function(forcefield_host_lib name dir)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.cpp)
  add_library(${name} STATIC ${sources})
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_include_directories(${name} SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(${name} PUBLIC forcefield_core nlohmann_json::nlohmann_json
                        ${OpenCV_LIBS} PRIVATE forcefield_warnings)
endfunction()
# What every host program shares: the progress printer and clock, and output directories written
# atomically (util/output_dir.h).
add_library(forcefield_util STATIC util/progress.cpp util/output_dir.cpp)
target_include_directories(forcefield_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(forcefield_util PUBLIC forcefield_core forcefield_sanitizers
                      PRIVATE nlohmann_json::nlohmann_json forcefield_warnings)
forcefield_host_lib(forcefield_io dataset)
# zlib's crc32: the checksum of each array in volume.json (the one Python's zlib.crc32 computes).
target_link_libraries(forcefield_io PRIVATE ZLIB::ZLIB)
forcefield_host_lib(forcefield_scene scene)
forcefield_host_lib(forcefield_figures figures)
# Robot and operator side (Panda kinematics, impedance control, TTI haptics, closed-loop simulation).
forcefield_host_lib(forcefield_control control)
target_link_libraries(forcefield_control PUBLIC forcefield_scene)
# A changing world during a simulate run (simulate/live_world.h): render, self-filter, fuse live.
forcefield_host_lib(forcefield_simulate simulate)
target_link_libraries(forcefield_simulate PUBLIC forcefield_engine forcefield_control forcefield_scene forcefield_util)
# The paper's experiment (forcefield demo): uses the GPU engine and every host library.
forcefield_host_lib(forcefield_demo demo)
target_link_libraries(forcefield_demo PUBLIC forcefield_engine forcefield_io forcefield_scene forcefield_figures
                      forcefield_util)

# The service's wire formats (ingest frames, control requests; docs/protocol.md): engine-free, shared
# by the service, its clients and the fuzz targets (fuzz/).
file(GLOB FORCEFIELD_PROTOCOL_SOURCES CONFIGURE_DEPENDS protocol/*.cpp)
add_library(forcefield_protocol STATIC ${FORCEFIELD_PROTOCOL_SOURCES})
target_include_directories(forcefield_protocol PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(forcefield_protocol PUBLIC forcefield_core nlohmann_json::nlohmann_json
                      PRIVATE forcefield_warnings)

# The C++ client of `forcefield serve` and what the service shares with it (docs/client.md): the
# endpoints, the real-time segment's layout, seqlock and mapping, and the ZeroMQ control/ingest
# client. No Vulkan, no engine; the service links it for the segment and the endpoints.
file(GLOB FORCEFIELD_CLIENT_SOURCES CONFIGURE_DEPENDS client/*.cpp)
add_library(forcefield_client STATIC ${FORCEFIELD_CLIENT_SOURCES})
target_include_directories(forcefield_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(forcefield_client PUBLIC forcefield_protocol forcefield_core cppzmq nlohmann_json::nlohmann_json
                      Threads::Threads rt forcefield_sanitizers PRIVATE forcefield_warnings)

add_library(forcefield_host INTERFACE)
target_link_libraries(forcefield_host INTERFACE forcefield_io forcefield_scene forcefield_figures forcefield_demo
                      forcefield_control forcefield_simulate forcefield_util)

# The strict typed option values and their CLI11 options (host/cli/option_types.h), a library of
# its own so that tests/cli links it without the commands.
add_library(forcefield_cli_options STATIC cli/option_types.cpp)
target_include_directories(forcefield_cli_options PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(forcefield_cli_options PUBLIC forcefield_core CLI11::CLI11 forcefield_sanitizers
                      PRIVATE forcefield_warnings)

# The service (forcefield serve, docs/service.md): ingest, integration, real-time and control threads
# over one engine. Its real-time plane shares the segment layout with the client library.
file(GLOB FORCEFIELD_SERVICE_SOURCES CONFIGURE_DEPENDS service/*.cpp)
add_library(forcefield_service STATIC ${FORCEFIELD_SERVICE_SOURCES})
target_include_directories(forcefield_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(forcefield_service PUBLIC forcefield_engine forcefield_control forcefield_io forcefield_protocol forcefield_client
                      forcefield_util cppzmq nlohmann_json::nlohmann_json Threads::Threads PRIVATE forcefield_warnings)

file(GLOB FORCEFIELD_CLI_SOURCES CONFIGURE_DEPENDS cli/*.cpp)
list(REMOVE_ITEM FORCEFIELD_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/cli/option_types.cpp)
add_executable(forcefield ${FORCEFIELD_CLI_SOURCES})
target_link_libraries(forcefield PRIVATE forcefield_cli_options forcefield_engine forcefield_host forcefield_demo
                      forcefield_service forcefield_client forcefield_warnings spdlog::spdlog Threads::Threads)
