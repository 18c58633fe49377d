# libFuzzer harnesses (clang, HIGHER_FUZZ=ON; scripts/fuzz.sh builds and runs them). Seed
# corpora live in corpus/<harness>/; inputs that once crashed become regression tests beside them.
foreach(harness parse_instruction record_line config)
  add_executable(${harness}_fuzz ${harness}_fuzz.cc)
  target_compile_options(${harness}_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_options(${harness}_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${harness}_fuzz PRIVATE data envs)
endforeach()

# The project config through --set: cli's reader and the agent's and generator's config readers,
# compiled in (their libraries link torch, which this build leaves out).
add_executable(set_override_fuzz set_override_fuzz.cc ${PROJECT_SOURCE_DIR}/cli/config_file.cc
               ${PROJECT_SOURCE_DIR}/agent/config.cc ${PROJECT_SOURCE_DIR}/instruction_gen/config.cc)
target_compile_options(set_override_fuzz PRIVATE -fsanitize=fuzzer)
target_link_options(set_override_fuzz PRIVATE -fsanitize=fuzzer)
target_link_libraries(set_override_fuzz PRIVATE envs tokenizer)
