// Training options for short test runs: two blocks, region goals only, small and quick.
#pragma once

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "agent/train.h"
#include "tests/run_metrics.h"  // MetricsWithoutWallTime, for the tests that train

namespace higher {

// A run directory under the test's temporary folder, emptied.
inline std::string FreshRunDirectory(const std::string& name) {
  const std::string path = testing::TempDir() + "/" + name;
  std::filesystem::remove_all(path);
  return path;
}

inline TrainOptions QuickOptions(const std::string& out) {
  TrainOptions options;
  options.env.num_blocks = 2;
  options.env.task_weights = {0, 1, 0};
  options.agent.batch_size = 64;
  options.agent.learning_starts = 500;
  options.agent.epsilon_steps = 3000;
  options.agent.eval_every = 3000;
  options.agent.eval_episodes = 60;
  options.agent.replay_capacity = 20000;
  options.agent.num_envs = 4;
  options.steps = 6000;
  options.out = out;
  return options;
}

}  // namespace higher
