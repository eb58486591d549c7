# Warnings as an INTERFACE target (as vk-bootstrap does) and the sanitizer switch.
option(FORCEFIELD_WERROR "Treat the warnings of forcefield_warnings as errors (-Werror)" OFF)
add_library(forcefield_warnings INTERFACE)
target_compile_options(forcefield_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
if(FORCEFIELD_WERROR)
  target_compile_options(forcefield_warnings INTERFACE -Werror)
endif()

add_library(forcefield_sanitizers INTERFACE)
if(FORCEFIELD_SANITIZE AND FORCEFIELD_TSAN)
  message(FATAL_ERROR "FORCEFIELD_SANITIZE (ASan) and FORCEFIELD_TSAN cannot be combined: build them apart")
endif()
if(FORCEFIELD_TSAN)
  target_compile_options(forcefield_sanitizers INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(forcefield_sanitizers INTERFACE -fsanitize=thread)
endif()
if(FORCEFIELD_SANITIZE)
  target_compile_options(forcefield_sanitizers INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(forcefield_sanitizers INTERFACE -fsanitize=address,undefined)
endif()
