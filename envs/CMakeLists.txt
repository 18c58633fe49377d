# The block world: physics, instruction language, oracle, rendering. No torch here.
add_library(envs
  config.cc
  block_world.cc
  goal.cc
  language.cc
  oracle.cc
  vec_env.cc
  render.cc
  expert.cc
  bit_flip.cc
)
target_include_directories(envs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(envs
  PUBLIC base mujoco::mujoco Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE PkgConfig::OSMESA PNG::PNG GIF::GIF)
