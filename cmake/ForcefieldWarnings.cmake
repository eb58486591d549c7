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
# The sanitizer builds compile at -O1 with line tables only (-g1), after the build type's -O3 -g
# (the last -O and -g on the command line win). Instrumented code at -O3 -g takes about four times
# as long to compile (host/control/impedance.cpp with ASan + UBSan on the 2-core VM: 117 s at
# -O3 -g, 30 s at -O1 -g1, the same as the plain -O3 -g build), and the sanitizer builds are most
# of CI's time. -O1 is what the sanitizers' own documentation recommends; -g1 keeps the file:line
# of every frame in their reports.
set(FORCEFIELD_SANITIZER_OPT -O1 -g1)
if(FORCEFIELD_TSAN)
  target_compile_options(forcefield_sanitizers INTERFACE ${FORCEFIELD_SANITIZER_OPT}
    -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(forcefield_sanitizers INTERFACE -fsanitize=thread)
endif()
if(FORCEFIELD_SANITIZE)
  target_compile_options(forcefield_sanitizers INTERFACE ${FORCEFIELD_SANITIZER_OPT}
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(forcefield_sanitizers INTERFACE -fsanitize=address,undefined)
endif()
