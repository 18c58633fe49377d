# The hindsight instruction generator (HIGhER):
#   instruction_gen_kernel: the goal decoder's forward and backward as BLAS products (plain C++)
#   instruction_gen_models: the generator and the achievement checker; torch stays in models.cc,
#                           its network (generator_net.h) and its one layer
#                           (linear_beside_shared.cc), behind a precompiled header
#   instruction_gen:        config, the `higher` relabel source (no oracle in its type), and the
#                           offline tools (dataset pairs, training, the oracle-scored report)
add_library(instruction_gen_kernel STATIC goal_kernel.cc)
target_include_directories(instruction_gen_kernel PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(instruction_gen_kernel PUBLIC envs agent_kernel)
# As for agent_kernel: the relu selects vectorize, and no result changes.
target_compile_options(instruction_gen_kernel PRIVATE -fno-trapping-math)

add_library(instruction_gen_models STATIC models.cc linear_beside_shared.cc)
target_include_directories(instruction_gen_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(instruction_gen_models PUBLIC envs tokenizer agent_relabel instruction_gen_kernel nlohmann_json::nlohmann_json ${TORCH_LIBRARIES})
target_compile_options(instruction_gen_models PRIVATE ${TORCH_CXX_FLAGS})
target_precompile_headers(instruction_gen_models PRIVATE <torch/torch.h>)

add_library(instruction_gen STATIC config.cc higher_relabel.cc offline.cc label.cc)
target_link_libraries(instruction_gen PUBLIC instruction_gen_models agent_core data)
