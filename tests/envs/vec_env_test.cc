#include "envs/vec_env.h"

#include <gtest/gtest.h>

namespace higher {
namespace {

// Runs `steps` batched steps with fixed actions and returns the final observations.
std::vector<float> Roll(int num_threads, bool async) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  VecEnv envs(model, 4, GoalSplit::kTrain, num_threads);
  std::vector<float> observations(envs.size() * envs.observation_size());
  std::vector<StepResult> results(envs.size());
  const uint64_t seeds[4] = {1, 2, 3, 4};
  envs.Reset(seeds, observations.data());
  for (int step = 0; step < 5; ++step) {
    std::vector<int> actions(envs.size());
    for (int i = 0; i < envs.size(); ++i) actions[i] = (step * 5 + i * 3) % envs.num_actions();
    if (async) {
      envs.StepAsync(actions.data(), observations.data(), results.data());
      envs.Wait();
    } else {
      envs.Step(actions.data(), observations.data(), results.data());
    }
  }
  return observations;
}

TEST(VecEnv, ThreadsGiveTheSameResultsAsTheCallerThread) {
  const std::vector<float> serial = Roll(0, false);
  EXPECT_EQ(Roll(2, false), serial);
  EXPECT_EQ(Roll(2, true), serial);
  EXPECT_EQ(Roll(1, true), serial);
}

TEST(VecEnv, MatchesSingleEnvironments) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  VecEnv envs(model, 2, GoalSplit::kTrain, 2);
  std::vector<float> observations(2 * envs.observation_size());
  const uint64_t seeds[2] = {10, 11};
  envs.Reset(seeds, observations.data());
  BlockWorld single(model);
  std::vector<float> observation(single.observation_size());
  single.Reset(11, observation.data());
  EXPECT_TRUE(std::equal(observation.begin(), observation.end(),
                         observations.begin() + envs.observation_size()));
  EXPECT_EQ(envs.env(1).goal(), single.goal());
}

TEST(VecEnv, WorkerErrorsReachTheCaller) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  VecEnv envs(model, 2, GoalSplit::kTrain, 2);
  std::vector<float> observations(2 * envs.observation_size());
  std::vector<StepResult> results(2);
  const uint64_t seeds[2] = {1, 2};
  envs.Reset(seeds, observations.data());
  const int actions[2] = {0, 999};
  EXPECT_THROW(envs.Step(actions, observations.data(), results.data()), std::out_of_range);
  const int valid[2] = {0, 1};
  EXPECT_NO_THROW(envs.Step(valid, observations.data(), results.data()));  // still usable
}

}  // namespace
}  // namespace higher
