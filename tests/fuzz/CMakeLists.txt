# libFuzzer harnesses (clang, HIGHER_FUZZ=ON; scripts/fuzz.sh builds and runs them). Seed
# corpora live in corpus/<harness>/; inputs that once crashed become regression tests beside them.
foreach(harness parse_instruction record_line config)
  add_executable(${harness}_fuzz ${harness}_fuzz.cc)
  target_compile_options(${harness}_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_options(${harness}_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${harness}_fuzz PRIVATE data envs)
endforeach()
