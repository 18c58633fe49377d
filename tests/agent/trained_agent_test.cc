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
