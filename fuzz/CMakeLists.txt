# One libFuzzer target per decoder a peer can reach; the seed corpora are in fuzz/corpus/<name>/
# and fuzz/run.sh runs each for a fixed time (CI: 30 s each). docs/protocol.md, "Fuzzing", lists
# the longer runs and what they found.
add_custom_target(forcefield_fuzzers)
foreach(name frame_message control_message realtime_segment)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${name} PRIVATE forcefield_protocol)
  add_dependencies(forcefield_fuzzers fuzz_${name})
endforeach()
# The real-time segment's readers are in the client library (shared memory, no Vulkan).
target_link_libraries(fuzz_realtime_segment PRIVATE forcefield_client)
