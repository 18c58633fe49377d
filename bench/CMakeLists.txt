# Benchmarks: commands that print JSON (learning quality and speed live here, not in tests).
add_executable(bench_her_bit_flip her_bit_flip.cc)
target_link_libraries(bench_her_bit_flip PRIVATE agent_torch CLI11::CLI11)

add_executable(bench_learner_update learner_update.cc)
target_link_libraries(bench_learner_update PRIVATE agent_torch envs CLI11::CLI11 ${CMAKE_DL_LIBS})

add_executable(bench_allreduce allreduce.cc)
target_link_libraries(bench_allreduce PRIVATE agent_torch agent_distributed envs CLI11::CLI11)
