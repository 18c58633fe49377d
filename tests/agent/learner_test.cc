#include "agent/learner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "envs/goal.h"

namespace higher {
namespace {

constexpr int kObs = 5, kActions = 4, kVocab = 8, kTokens = 6;

Batch FixedBatch(int rows, float reward) {
  Batch batch;
  batch.Resize(rows, kObs, kTokens);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> unit(-1, 1);
  for (float& x : batch.observations) x = unit(rng);
  for (float& x : batch.next_observations) x = unit(rng);
  for (int i = 0; i < rows; ++i) {
    batch.tokens[i * kTokens] = 2;
    batch.tokens[i * kTokens + 1] = 4 + i % 3;
    batch.tokens[i * kTokens + 2] = 3;
    batch.lengths[i] = 3;
    batch.actions[i] = i % kActions;
    batch.returns[i] = reward;
    batch.discounts[i] = 0.5f;
  }
  return batch;
}

// These tests feed generic 5-float observations, which only the MLP state network reads.
AgentConfig MlpConfig() {
  AgentConfig config;
  config.state_net = "mlp";
  return config;
}

std::vector<float> Q(const Learner& learner, const Batch& batch) {
  std::vector<float> q(batch.size * kActions);
  learner.QValues(batch.observations.data(), batch.tokens.data(), batch.lengths.data(), batch.size, kTokens, q.data());
  return q;
}

TEST(Learner, CheckpointRoundTripGivesIdenticalQValues) {
  UseOneComputeThread();
  AgentConfig config = MlpConfig();
  config.gamma = 0.5;
  Learner learner(config, kObs, kActions, kVocab, kTokens, 1);
  const Batch batch = FixedBatch(16, 1.0f);
  for (int i = 0; i < 5; ++i) learner.Update(batch);
  const std::string bytes = learner.Serialize();

  Learner restored(config, kObs, kActions, kVocab, kTokens, 99);  // other initial weights
  EXPECT_NE(Q(restored, batch), Q(learner, batch));
  restored.Deserialize(bytes);
  EXPECT_EQ(Q(restored, batch), Q(learner, batch));
  EXPECT_EQ(restored.updates(), 5);
  // The optimizer state came along: the next update matches too.
  learner.Update(batch);
  restored.Update(batch);
  EXPECT_EQ(Q(restored, batch), Q(learner, batch));

  EXPECT_THROW(restored.Deserialize(bytes.substr(0, bytes.size() / 2)), std::runtime_error);
  Learner wider(config, kObs + 1, kActions, kVocab, kTokens, 1);
  EXPECT_THROW(wider.Deserialize(bytes), std::runtime_error);
}

TEST(Learner, UpdatesFitTheTargetsAndClipKeepsQBounded) {
  AgentConfig config = MlpConfig();
  config.gamma = 0.9;
  config.learning_rate = 1e-2;
  Learner learner(config, kObs, kActions, kVocab, kTokens, 2);
  Batch batch = FixedBatch(32, 1.0f);
  // Every transition bootstraps from itself with reward 1: unclipped, Q would grow towards 10.
  batch.next_observations = batch.observations;
  batch.discounts.assign(batch.size, 0.9f);
  float first_loss = 0, mean_q = 0;
  for (int i = 0; i < 400; ++i) {
    const UpdateStats stats = learner.Update(batch);
    if (i == 0) first_loss = stats.loss;
    mean_q = stats.mean_q;
    ASSERT_TRUE(stats.finite);
  }
  EXPECT_LE(mean_q, 1.0f / (1 - 0.9f) + 0.5f);
  EXPECT_GT(mean_q, 1.0f);
  EXPECT_GT(first_loss, 0.0f);
}

TEST(Learner, NonFiniteBatchesAreSkipped) {
  AgentConfig config = MlpConfig();
  Learner learner(config, kObs, kActions, kVocab, kTokens, 3);
  Batch batch = FixedBatch(8, 1.0f);
  const std::vector<float> before = Q(learner, batch);
  Batch poisoned = batch;
  poisoned.returns[0] = std::nanf("");
  const UpdateStats stats = learner.Update(poisoned);
  EXPECT_FALSE(stats.finite);
  EXPECT_EQ(learner.updates(), 0);
  EXPECT_EQ(Q(learner, batch), before);
}

TEST(Learner, GreedyActionsAreTheArgmax) {
  AgentConfig config = MlpConfig();
  Learner learner(config, kObs, kActions, kVocab, kTokens, 4);
  const Batch batch = FixedBatch(10, 0.0f);
  const std::vector<float> q = Q(learner, batch);
  std::vector<int> actions(batch.size);
  learner.GreedyActions(batch.observations.data(), batch.tokens.data(), batch.lengths.data(), batch.size, kTokens,
                        actions.data());
  for (int i = 0; i < batch.size; ++i) {
    for (int a = 0; a < kActions; ++a) EXPECT_GE(q[i * kActions + actions[i]], q[i * kActions + a]);
  }
}

// The blocks network scores each slot's pushes from that slot's own code, so moving a block to
// another slot moves its Q-values with it: what the agent does depends on the colour named,
// not on the slot the colour landed in.
TEST(Learner, BlocksNetworkFollowsABlockAcrossSlots) {
  UseOneComputeThread();
  // Plain, with slot attention, and with slot attention and the colour-free instruction code.
  for (const int variant : {0, 1, 2}) {
    SCOPED_TRACE("variant " + std::to_string(variant));
    AgentConfig config;
    config.state_net = "blocks";
    config.slot_attention = variant >= 1;
    config.colour_free_code = variant == 2;
    constexpr int kBlocks = 3, kDirections = 8;
    const int obs_size = ObservationSize(kBlocks), num_actions = kBlocks * kDirections;
    const std::vector<int32_t> colour_tokens = {3, 4, 5, 6, 7};  // stand-ins for the colour words' ids
    Learner learner(config, obs_size, num_actions, kVocab, kTokens, 5, colour_tokens);
    EXPECT_THROW(Learner(config, kObs, kActions, kVocab, kTokens, 5, colour_tokens), std::invalid_argument);
    if (config.colour_free_code) {
      EXPECT_THROW(Learner(config, obs_size, num_actions, kVocab, kTokens, 5), std::invalid_argument);
    }

    WorldState state;
    state.num_blocks = kBlocks;
    state.colors = {Color::kRed, Color::kBlue, Color::kYellow};
    state.positions = {Eigen::Vector2d(-0.2, 0.1), Eigen::Vector2d(0.15, -0.05), Eigen::Vector2d(0.0, 0.25)};
    state.pusher = Eigen::Vector2d(0.3, -0.3);
    WorldState rotated = state;  // slot i of `rotated` holds the block of slot (i + 1) % 3
    for (int i = 0; i < kBlocks; ++i) {
      rotated.colors[i] = state.colors[(i + 1) % kBlocks];
      rotated.positions[i] = state.positions[(i + 1) % kBlocks];
    }
    std::vector<float> observations(2 * obs_size);
    EncodeObservation(state, observations.data());
    EncodeObservation(rotated, observations.data() + obs_size);
    const std::vector<int32_t> tokens = {2, 5, 3, 0, 0, 0, 2, 5, 3, 0, 0, 0};
    const std::vector<int32_t> lengths = {3, 3};
    std::vector<float> q(2 * num_actions);
    learner.QValues(observations.data(), tokens.data(), lengths.data(), 2, kTokens, q.data());
    for (int slot = 0; slot < kBlocks; ++slot) {
      const int moved_to = (slot + kBlocks - 1) % kBlocks;
      for (int d = 0; d < kDirections; ++d) {
        EXPECT_NEAR(q[slot * kDirections + d], q[num_actions + moved_to * kDirections + d], 1e-5)
            << "slot " << slot << " direction " << d;
      }
    }
  }
}

}  // namespace
}  // namespace higher
