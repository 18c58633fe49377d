# The learning core, in libraries so that each program links only what it uses:
#   agent_core:    config and the replay buffer with hindsight (plain C++)
#   agent_kernel:  the default Q-network's forward and backward as BLAS products, and Adam and
#                  the target's Polyak average each in one pass (plain C++)
#   agent_torch:   the Q-network and learner; torch stays in these files, behind a
#                  precompiled header (one torch translation unit costs ~25 s and 1.2 GB)
#   agent_relabel: the oracle relabel source, its instruction token tables (SentencePiece), the
#                  mislabelling one of labeller-error experiments, and the memo of what token
#                  ids read as
add_library(agent_core STATIC config.cc replay.cc action_likelihood.cc)
target_include_directories(agent_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(agent_core PUBLIC envs nlohmann_json::nlohmann_json)

add_library(agent_kernel STATIC blocks_kernel.cc adam_step.cc polyak_average.cc)
target_include_directories(agent_kernel PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(agent_kernel PUBLIC envs BLAS::BLAS)
# -fno-trapping-math lets GCC compute both sides of a float select, so that the loops with a
# relu's select vectorize; it changes no result (only which floating-point exception flags may
# be raised). -ffp-contract=off keeps a * b + c two roundings in the kernel's AVX2 copy, as in
# its baseline copy (blocks_kernel.cc).
target_compile_options(agent_kernel PRIVATE -fno-trapping-math -ffp-contract=off)
# Adam's square roots vectorize only when they need not set errno (they never see a negative).
set_source_files_properties(adam_step.cc PROPERTIES COMPILE_OPTIONS -fno-math-errno)

add_library(agent_torch STATIC q_network.cc learner.cc bit_flip_her.cc throughput.cc)
target_link_libraries(agent_torch PUBLIC agent_core agent_kernel ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})
target_compile_options(agent_torch PRIVATE ${TORCH_CXX_FLAGS})
target_precompile_headers(agent_torch PRIVATE <torch/torch.h>)

# The ranks of a data-parallel run: libtorch's c10d with the Gloo backend (libgloo-dev gives the
# headers ProcessGroupGloo.hpp includes; libtorch_cpu holds c10d itself; glog is c10d's logger).
add_library(agent_distributed STATIC distributed.cc)
target_include_directories(agent_distributed PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(agent_distributed PRIVATE USE_C10D_GLOO)
target_compile_options(agent_distributed PRIVATE ${TORCH_CXX_FLAGS})
target_link_libraries(agent_distributed PUBLIC ${TORCH_LIBRARIES} gloo glog)

add_library(agent_relabel STATIC relabel.cc mislabelling.cc readings.cc)
target_link_libraries(agent_relabel PUBLIC agent_core tokenizer)

# The training loop: collection, evaluation, checkpoints (no torch headers: it uses learner.h).
add_library(agent_train STATIC train.cc training_run.cc run_directory.cc rank_agreement.cc checkpoint.cc evaluate.cc
            trained_agent.cc)
target_link_libraries(agent_train PUBLIC agent_torch agent_distributed agent_relabel data)
