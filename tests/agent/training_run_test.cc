#include "agent/training_run.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "tests/agent/quick_train.h"

namespace higher {
namespace {

std::string FreshRun(const std::string& name) { return FreshRunDirectory("training_run_test_" + name); }

// Before learning_starts transitions the learner only owes its updates; then it pays them,
// whole ones only, and keeps the fraction.
TEST(TrainingRun, LearnOwesUpdatesUntilTheBufferHoldsLearningStarts) {
  const TrainOptions options = QuickOptions(FreshRun("learn"));
  TrainingRun run(options);
  run.Begin();
  run.BeginEpisodes();
  run.Learn(2.0);
  EXPECT_EQ(run.updates(), 0);
  EXPECT_DOUBLE_EQ(run.owed_updates(), 2.0);
  while (run.replay().transitions() < options.agent.learning_starts) {
    run.Collect();
    run.Meet();
  }
  run.Learn(1.5);
  EXPECT_EQ(run.updates(), 3);
  EXPECT_DOUBLE_EQ(run.owed_updates(), 0.5);
}

// Collect stages the episodes it finishes; only Meet puts them in the buffer, all of them.
TEST(TrainingRun, CollectStagesFinishedEpisodesAndMeetStoresThem) {
  const TrainOptions options = QuickOptions(FreshRun("meet"));
  TrainingRun run(options);
  run.Begin();
  run.BeginEpisodes();
  for (int t = 0; t < options.env.max_steps; ++t) run.Collect();
  const int staged = run.finished_episodes();
  EXPECT_GE(staged, options.agent.num_envs) << "every episode ends within max_steps";
  EXPECT_EQ(run.replay().episodes_stored(), 0);
  run.Meet();
  EXPECT_EQ(run.replay().episodes_stored(), staged);
  EXPECT_EQ(run.finished_episodes(), 0);
}

// A round counts one env step per env, and a run refuses a directory that already holds one.
TEST(TrainingRun, AStepCountsOneEnvStepPerEnvAndASecondRunIsRefused) {
  TrainOptions options = QuickOptions(FreshRun("step"));
  options.steps = 40;
  options.agent.eval_episodes = 2;
  {
    TrainingRun run(options);
    run.Begin();
    run.BeginEpisodes();
    run.Step();
    EXPECT_EQ(run.env_steps(), options.agent.num_envs);
    run.Checkpoint(0);
  }
  EXPECT_THROW(TrainingRun again(options), std::runtime_error);
}

}  // namespace
}  // namespace higher
