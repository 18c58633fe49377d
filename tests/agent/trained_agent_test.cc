#include "agent/trained_agent.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "agent/checkpoint.h"
#include "envs/block_world.h"
#include "tests/agent/quick_train.h"

namespace higher {
namespace {

// A short run, exported without its replay buffer, acts exactly as the run's own checkpoint.
TEST(TrainedAgent, ExportedModelActsAsTheRunAndIsSmall) {
  const std::string run = testing::TempDir() + "/trained_agent_run";
  std::filesystem::remove_all(run);
  TrainOptions options = QuickOptions(run);
  options.steps = 3000;
  Train(options);
  const std::string model = testing::TempDir() + "/trained_agent_model.bin";
  ExportAgent(run, model);
  EXPECT_LT(std::filesystem::file_size(model), std::filesystem::file_size(run + "/checkpoint.bin"));
  const auto sections = ReadCheckpoint(model);
  EXPECT_EQ(sections.count("replay"), 0u);
  EXPECT_EQ(sections.count("learner"), 1u);

  const TrainedAgent from_run = LoadTrainedAgent(run);
  const TrainedAgent exported = LoadTrainedAgent(model);
  EXPECT_EQ(exported.env.num_blocks, 2);
  EXPECT_EQ(exported.meta["env_steps"], 3000);
  auto world_model = std::make_shared<const WorldModel>(exported.env);
  BlockWorld world(world_model);
  std::vector<float> observation(world.observation_size());
  for (uint64_t seed = 0; seed < 20; ++seed) {
    world.Reset(seed, observation.data());
    const std::string text = "move the " + std::string(ColorName(world.State().colors[0])) + " block into the centre";
    EXPECT_EQ(exported.Act(observation.data(), text), from_run.Act(observation.data(), text)) << seed;
  }

  // The same weights in a world of 4 blocks: 32 pushes, any of them a block of that world's.
  const TrainedAgent four = LoadTrainedAgent(model, 4);
  EXPECT_EQ(four.env.num_blocks, 4);
  EXPECT_EQ(four.trained_blocks, 2);
  EXPECT_EQ(four.learner->num_actions(), 32);
  EXPECT_EQ(four.learner->observation_size(), ObservationSize(4));
  const std::vector<float> trained_weights = exported.learner->Weights(), four_weights = four.learner->Weights();
  ASSERT_EQ(four_weights.size(), trained_weights.size());
  EXPECT_TRUE(std::equal(trained_weights.begin(), trained_weights.begin() + trained_weights.size() / 2, four_weights.begin()));
  BlockWorld world4(std::make_shared<const WorldModel>(four.env));
  std::vector<float> observation4(world4.observation_size());
  world4.Reset(3, observation4.data());
  const int action = four.Act(observation4.data(), "move the " + std::string(ColorName(world4.State().colors[3])) + " block into the centre");
  EXPECT_GE(action, 0);
  EXPECT_LT(action, 32);
  // Its own count is no change at all.
  EXPECT_EQ(LoadTrainedAgent(model, 2).learner->Weights(), exported.learner->Weights());
  try {
    LoadTrainedAgent(model, 6);
    FAIL() << "6 blocks loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("env.num_blocks: expected a whole number from 2 to 5, got 6"), std::string::npos) << e.what();
  }
}

// An agent whose first layer reads the whole observation acts only in its own world, and says so.
TEST(TrainedAgent, AnMlpAgentIsRefusedAnotherBlockCount) {
  const std::string run = testing::TempDir() + "/trained_agent_mlp";
  std::filesystem::remove_all(run);
  TrainOptions options = QuickOptions(run);
  options.agent.state_net = "mlp";
  options.agent.slot_attention = false;
  options.agent.colour_free_code = false;
  options.steps = 600;
  options.agent.eval_every = 600;
  options.agent.eval_episodes = 4;
  Train(options);
  EXPECT_EQ(LoadTrainedAgent(run, 2).env.num_blocks, 2);
  try {
    LoadTrainedAgent(run, 3);
    FAIL() << "an MLP agent loaded for 3 blocks";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("agent.state_net \"mlp\" reads the whole observation"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("acts only with the 2 blocks it was trained with"), std::string::npos) << e.what();
  }
}

TEST(TrainedAgent, BadPathsGiveOneLineErrors) {
  const std::string empty = testing::TempDir() + "/trained_agent_empty";
  std::filesystem::remove_all(empty);
  std::filesystem::create_directories(empty);
  try {
    LoadTrainedAgent(empty);
    FAIL() << "an empty directory loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no checkpoint.bin or agent.bin"), std::string::npos) << e.what();
  }
  const std::string junk = empty + "/agent.bin";
  std::ofstream(junk) << "not a checkpoint";
  try {
    LoadTrainedAgent(empty);
    FAIL() << "junk loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("not a higher checkpoint"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace higher
