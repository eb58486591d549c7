# forcefield_core: geometry, validation and the double-precision CPU twins of the integration
# passes (src/integration/: volume, projective integrator, block culler, depth pyramid), no Vulkan.
file(GLOB FORCEFIELD_CORE_SOURCES CONFIGURE_DEPENDS src/core/*.cpp src/integration/*.cpp)
add_library(forcefield_core STATIC ${FORCEFIELD_CORE_SOURCES})
target_include_directories(forcefield_core PUBLIC include)
target_link_libraries(forcefield_core PUBLIC Eigen3::Eigen forcefield_sanitizers
                      PRIVATE forcefield_warnings)

# forcefield_forces: the force computation on the CPU, double precision, no Vulkan: the literal
# reference CpuForceQuery, and the optimised evaluator (compute_forces_cpu and the host path).
file(GLOB FORCEFIELD_FORCES_SOURCES CONFIGURE_DEPENDS src/forces/*.cpp)
if(FORCEFIELD_FORCES_SOURCES)
  add_library(forcefield_forces STATIC ${FORCEFIELD_FORCES_SOURCES})
  target_link_libraries(forcefield_forces PUBLIC forcefield_core PRIVATE forcefield_warnings)
else()
  add_library(forcefield_forces INTERFACE)
  target_link_libraries(forcefield_forces INTERFACE forcefield_core)
endif()

# forcefield_engine: the Vulkan layer and one class per GPU pass.
file(GLOB FORCEFIELD_ENGINE_SOURCES CONFIGURE_DEPENDS src/vk/*.cpp src/gpu/*.cpp)
add_library(forcefield_engine STATIC ${FORCEFIELD_ENGINE_SOURCES})
target_include_directories(forcefield_engine PUBLIC include PRIVATE src)
target_link_libraries(forcefield_engine PUBLIC forcefield_core forcefield_forces Vulkan::Vulkan
                      spdlog::spdlog PRIVATE forcefield_warnings forcefield_shaders)
