# GoogleTest suites, mirroring the module folders.
include(GoogleTest)

# higher_test(name LIBRARIES lib... SOURCES file...)
function(higher_test name)
  cmake_parse_arguments(TEST "" "" "LIBRARIES;SOURCES" ${ARGN})
  add_executable(${name} ${TEST_SOURCES})
  target_link_libraries(${name} PRIVATE ${TEST_LIBRARIES} GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

higher_test(base_test LIBRARIES base SOURCES base/file_util_test.cc base/stats_test.cc base/text_util_test.cc)
higher_test(envs_test LIBRARIES envs GIF::GIF SOURCES
  envs/block_world_test.cc
  envs/config_test.cc
  envs/expert_test.cc
  envs/goal_test.cc
  envs/language_test.cc
  envs/oracle_test.cc
  envs/render_test.cc
  envs/vec_env_test.cc
)

higher_test(tokenizer_test LIBRARIES tokenizer envs SOURCES tokenizer/tokenizer_test.cc)
higher_test(data_test LIBRARIES data ${HDF5_C_LIBRARIES} SOURCES data/records_test.cc data/dataset_tools_test.cc data/minari_test.cc)
target_include_directories(data_test PRIVATE ${HDF5_INCLUDE_DIRS})  # minari_test reads the file's layout itself
if(HIGHER_SANITIZE)
  return()  # the torch modules are not in the sanitizer build
endif()

# torch and SentencePiece in one process: the test binary itself checks they coexist.
higher_test(agent_test LIBRARIES agent_train
            SOURCES agent/config_test.cc agent/replay_test.cc agent/relabel_test.cc agent/learner_test.cc
                    agent/q_network_test.cc agent/blocks_kernel_test.cc agent/train_test.cc agent/training_run_test.cc agent/evaluate_test.cc agent/trained_agent_test.cc
                    agent/distributed_test.cc
                    agent/bit_flip_her_test.cc agent/offline_loss_test.cc agent/mislabelling_test.cc agent/readings_test.cc
                    agent/adam_step_test.cc agent/polyak_average_test.cc)
target_compile_definitions(agent_test PRIVATE HIGHER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# learner_test and q_network_test check the networks' tensors against plain torch code.
target_compile_options(agent_test PRIVATE ${TORCH_CXX_FLAGS})

# The executable, driven as a user would.
higher_test(cli_test LIBRARIES nlohmann_json::nlohmann_json SOURCES cli/cli_test.cc cli/multi_host_test.cc)
target_compile_definitions(cli_test PRIVATE HIGHER_BINARY="$<TARGET_FILE:higher>"
                                            HIGHER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_include_directories(cli_test PRIVATE ${PROJECT_SOURCE_DIR})  # tests/run_metrics.h
add_dependencies(cli_test higher)

higher_test(instruction_gen_test LIBRARIES instruction_gen agent_train
            SOURCES instruction_gen/config_test.cc instruction_gen/models_test.cc instruction_gen/offline_test.cc
                    instruction_gen/higher_relabel_test.cc instruction_gen/label_test.cc
                    instruction_gen/linear_beside_shared_test.cc instruction_gen/goal_kernel_test.cc)
target_compile_definitions(instruction_gen_test PRIVATE HIGHER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# linear_beside_shared_test checks a layer against its concatenated form in torch, and
# goal_kernel_test the goal decoder's kernel against its torch network.
target_compile_options(instruction_gen_test PRIVATE ${TORCH_CXX_FLAGS})

# The Python module, through pytest with Debian's interpreter (python/: PYTHONPATH=build/python).
add_test(NAME python COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
set_tests_properties(python PROPERTIES ENVIRONMENT
  "PYTHONPATH=${CMAKE_BINARY_DIR}/python;HIGHER_BINARY=$<TARGET_FILE:higher>;OMP_NUM_THREADS=1")
