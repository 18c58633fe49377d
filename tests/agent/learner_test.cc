#include "agent/learner.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <random>
#include <sstream>

#include "agent/q_network.h"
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
  std::vector<float> q(batch.size * learner.num_actions());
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

// The default network's weights hold for any block count: a 3-block learner's weights, copied
// into learners of 2 to 5 blocks, score every slot's pushes as one shared network, so that
// reversing the slots reverses the Q-values, and on 3 blocks they are the original's.
TEST(Learner, BlocksNetworkWeightsActOnAnyBlockCount) {
  UseOneComputeThread();
  const AgentConfig config;  // the default: blocks network, slot attention, colour-free code
  const std::vector<int32_t> colour_tokens = {3, 4, 5, 6, 7};
  Learner three(config, ObservationSize(3), 3 * 8, kVocab, kTokens, 5, colour_tokens);
  const std::vector<int32_t> tokens = {2, 5, 3, 6, 0, 0, 2, 4, 7, 3, 0, 0};
  const std::vector<int32_t> lengths = {4, 4};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> position(-0.35, 0.35);
  for (int n = 2; n <= kMaxBlocks; ++n) {
    SCOPED_TRACE(std::to_string(n) + " blocks");
    Learner resized(config, ObservationSize(n), n * 8, kVocab, kTokens, 9, colour_tokens);
    resized.CopyOnlineFrom(three);
    WorldState state, reversed;
    state.num_blocks = reversed.num_blocks = n;
    for (int i = 0; i < n; ++i) {
      state.colors[i] = static_cast<Color>((i + 2) % kNumColors);
      state.positions[i] = Eigen::Vector2d(position(rng), position(rng));
    }
    state.pusher = reversed.pusher = Eigen::Vector2d(0.3, -0.3);
    for (int i = 0; i < n; ++i) {
      reversed.colors[i] = state.colors[n - 1 - i];
      reversed.positions[i] = state.positions[n - 1 - i];
    }
    const int obs_size = ObservationSize(n), actions = n * 8;
    std::vector<float> observations(2 * obs_size);
    EncodeObservation(state, observations.data());
    EncodeObservation(reversed, observations.data() + obs_size);
    // Row 0: the scene and the first instruction; row 1: the reversed scene and the same.
    const std::vector<int32_t> same_tokens = {tokens.begin(), tokens.begin() + kTokens};
    std::vector<int32_t> both(same_tokens);
    both.insert(both.end(), same_tokens.begin(), same_tokens.end());
    std::vector<float> q(2 * actions);
    resized.QValues(observations.data(), both.data(), lengths.data(), 2, kTokens, q.data());
    for (int slot = 0; slot < n; ++slot) {
      for (int d = 0; d < 8; ++d) {
        EXPECT_NEAR(q[slot * 8 + d], q[actions + (n - 1 - slot) * 8 + d], 1e-5) << "slot " << slot << " direction " << d;
      }
    }
    if (n == 3) {
      std::vector<float> original(2 * actions);
      three.QValues(observations.data(), tokens.data(), lengths.data(), 2, kTokens, original.data());
      std::vector<float> copied(2 * actions);
      resized.QValues(observations.data(), tokens.data(), lengths.data(), 2, kTokens, copied.data());
      for (int a = 0; a < 2 * actions; ++a) EXPECT_EQ(copied[a], original[a]) << a;
    }
  }
  // A network that reads the whole observation has no such copy.
  AgentConfig mlp = config;
  mlp.state_net = "mlp";
  Learner mlp3(mlp, ObservationSize(3), 24, kVocab, kTokens, 5, colour_tokens);
  Learner mlp4(mlp, ObservationSize(4), 32, kVocab, kTokens, 5, colour_tokens);
  EXPECT_THROW(mlp4.CopyOnlineFrom(mlp3), std::logic_error);
}

// A random batch for the default (blocks) network: one-hot colours, 2 to 5 real tokens.
Batch BlocksBatch(int rows, uint32_t seed, int kBlocks = 3) {
  Batch batch;
  batch.Resize(rows, ObservationSize(kBlocks), kTokens);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> position(-0.4f, 0.4f);
  for (std::vector<float>* side : {&batch.observations, &batch.next_observations}) {
    for (int i = 0; i < rows; ++i) {
      float* row = side->data() + i * batch.observation_size;
      for (int f = 0; f < batch.observation_size; ++f) row[f] = position(rng);
      for (int b = 0; b < kBlocks; ++b) {
        for (int c = 0; c < kNumColors; ++c) row[b * kFloatsPerBlock + 2 + c] = c == b ? 1.0f : 0.0f;
      }
    }
  }
  for (int i = 0; i < rows; ++i) {
    batch.lengths[i] = 2 + static_cast<int>(rng() % 4);
    for (int t = 0; t < batch.lengths[i]; ++t) batch.tokens[i * kTokens + t] = 1 + static_cast<int32_t>(rng() % (kVocab - 1));
    batch.actions[i] = static_cast<int64_t>(rng() % (kBlocks * 8));
    batch.returns[i] = rng() % 3 == 0 ? 1.0f : 0.0f;
    batch.discounts[i] = batch.returns[i] > 0 ? 0.0f : 0.5f;
  }
  return batch;
}

// The learner's update as first written, one tensor per parameter: per-parameter Adam,
// gradient clipping over the parameter list, and a per-parameter Polyak average.
struct ReferenceLearner {
  AgentConfig config;
  QNetwork online, target;
  std::unique_ptr<torch::optim::Adam> adam;

  ReferenceLearner(const AgentConfig& c, const QNetworkShape& shape, const std::string& checkpoint)
      : config(c), online(c, shape), target(c, shape) {
    std::istringstream in(checkpoint);
    torch::serialize::InputArchive archive, online_archive, target_archive;
    archive.load_from(in);
    archive.read("online", online_archive);
    archive.read("target", target_archive);
    online->load(online_archive);
    target->load(target_archive);
    adam = std::make_unique<torch::optim::Adam>(online->parameters(), torch::optim::AdamOptions(c.learning_rate));
  }

  void Update(const Batch& b) {
    const int n = b.size;
    int longest = 1;
    for (int i = 0; i < n; ++i) longest = std::max(longest, static_cast<int>(b.lengths[i]));
    const torch::Tensor tokens = torch::from_blob(const_cast<int32_t*>(b.tokens.data()), {n, b.token_length}, torch::kInt32)
                                     .narrow(1, 0, longest).to(torch::kInt64);
    const torch::Tensor lengths = torch::from_blob(const_cast<int32_t*>(b.lengths.data()), {n}, torch::kInt32).to(torch::kInt64);
    auto rows = [&](const std::vector<float>& data) {
      return torch::from_blob(const_cast<float*>(data.data()), {n, b.observation_size});
    };
    const torch::Tensor actions = torch::from_blob(const_cast<int64_t*>(b.actions.data()), {n, 1}, torch::kInt64);
    const torch::Tensor returns = torch::from_blob(const_cast<float*>(b.returns.data()), {n});
    const torch::Tensor discounts = torch::from_blob(const_cast<float*>(b.discounts.data()), {n});
    const InstructionCode codes = online->EncodeInstruction(tokens, lengths);
    torch::Tensor goal;
    {
      torch::NoGradGuard no_grad;
      const torch::Tensor next_target = target->forward(rows(b.next_observations), tokens, lengths);
      const torch::Tensor next_action = online->Head(rows(b.next_observations), codes.Detached()).argmax(1, true);
      goal = (returns + discounts * next_target.gather(1, next_action).squeeze(1)).clamp(0.0, 1.0 / (1 - config.gamma));
    }
    const torch::Tensor q = online->Head(rows(b.observations), codes).gather(1, actions).squeeze(1);
    const torch::Tensor loss = torch::nn::functional::huber_loss(
        q, goal, torch::nn::functional::HuberLossFuncOptions().delta(config.huber_delta));
    adam->zero_grad();
    loss.backward();
    torch::nn::utils::clip_grad_norm_(online->parameters(), config.grad_clip);
    adam->step();
    torch::NoGradGuard no_grad;
    auto source = online->parameters();
    auto destination = target->parameters();
    for (size_t i = 0; i < source.size(); ++i) destination[i].mul_(1 - config.tau).add_(source[i], config.tau);
  }

  // A checkpoint as the learner wrote them before its parameters were one tensor.
  std::string PerParameterCheckpoint(int64_t updates) const {
    torch::serialize::OutputArchive archive, online_archive, target_archive, optimizer_archive;
    online->save(online_archive);
    target->save(target_archive);
    adam->save(optimizer_archive);
    archive.write("online", online_archive);
    archive.write("target", target_archive);
    archive.write("optimizer", optimizer_archive);
    archive.write("updates", torch::tensor(updates, torch::kInt64));
    std::ostringstream out;
    archive.save_to(out);
    return out.str();
  }

  std::vector<float> Q(const Batch& b) {
    torch::NoGradGuard no_grad;
    const torch::Tensor tokens =
        torch::from_blob(const_cast<int32_t*>(b.tokens.data()), {b.size, b.token_length}, torch::kInt32).to(torch::kInt64);
    const torch::Tensor lengths = torch::from_blob(const_cast<int32_t*>(b.lengths.data()), {b.size}, torch::kInt32).to(torch::kInt64);
    const torch::Tensor q = online->forward(torch::from_blob(const_cast<float*>(b.observations.data()),
                                                             {b.size, b.observation_size}), tokens, lengths).contiguous();
    return std::vector<float>(q.data_ptr<float>(), q.data_ptr<float>() + q.numel());
  }
};

void ExpectNear(const std::vector<float>& a, const std::vector<float>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-4 + 1e-4 * std::abs(b[i])) << "value " << i;
}

// The learner keeps each network's parameters in one tensor, so that Adam, clipping and the
// Polyak average are one operation each: its updates must follow the per-parameter ones.
// A mixed world's batches hold one block count each, of any count: the learner made for 3 blocks
// gives every count's batch the loss and gradient of a learner made for that count, with the
// kernel (the default network) and with torch's autograd (no FiLM).
TEST(Learner, UpdatesOnBatchesOfAnyBlockCountAreThoseOfThatCountsLearner) {
  UseOneComputeThread();
  for (const bool kernel : {true, false}) {
    SCOPED_TRACE(kernel ? "kernel" : "torch");
    AgentConfig config;  // the default network
    config.film = kernel;
    const std::vector<int32_t> colour_tokens = {3, 4, 5, 6, 7};
    Learner three(config, ObservationSize(3), 24, kVocab, kTokens, 5, colour_tokens);
    for (int n = 2; n <= kMaxBlocks; ++n) {
      SCOPED_TRACE(std::to_string(n) + " blocks");
      Learner own(config, ObservationSize(n), n * 8, kVocab, kTokens, 5, colour_tokens);
      ASSERT_EQ(own.Weights(), three.Weights());  // the same seed draws the same weights for any count
      const Batch batch = BlocksBatch(32, 11 + n, n);
      std::vector<float> mixed_gradient, own_gradient;
      const UpdateStats mixed = three.LossAndGradient(batch, &mixed_gradient);
      const UpdateStats expected = own.LossAndGradient(batch, &own_gradient);
      EXPECT_NEAR(mixed.loss, expected.loss, 1e-6);
      ASSERT_EQ(mixed_gradient.size(), own_gradient.size());
      for (size_t k = 0; k < own_gradient.size(); ++k) ASSERT_NEAR(mixed_gradient[k], own_gradient[k], 1e-6) << k;
      EXPECT_EQ(three.ActionsFor(ObservationSize(n)), n * 8);
    }
  }
}

// Rows of several counts in one call (a mixed world's envs) act as each count's rows alone.
TEST(Learner, GreedyActionsByRowActsOnEachRowsOwnCount) {
  UseOneComputeThread();
  AgentConfig config;
  Learner learner(config, ObservationSize(5), 40, kVocab, kTokens, 5, {3, 4, 5, 6, 7});
  const int stride = ObservationSize(5);
  std::vector<float> rows;
  std::vector<int32_t> tokens, lengths;
  std::vector<int> sizes, expected;
  for (int i = 0; i < 8; ++i) {
    const int n = 2 + i % 4;
    const Batch one = BlocksBatch(1, 40 + i, n);
    std::vector<float> row(one.observations);
    row.resize(stride, 0.0f);
    rows.insert(rows.end(), row.begin(), row.end());
    tokens.insert(tokens.end(), one.tokens.begin(), one.tokens.end());
    lengths.push_back(one.lengths[0]);
    sizes.push_back(one.observation_size);
    int action = -1;
    learner.GreedyActions(one.observations.data(), one.tokens.data(), one.lengths.data(), 1, kTokens, &action,
                          one.observation_size);
    expected.push_back(action);
  }
  std::vector<int> actions(8, -1);
  GreedyActionsByRow(learner, rows.data(), stride, sizes.data(), tokens.data(), lengths.data(), 8, kTokens, actions.data());
  EXPECT_EQ(actions, expected);
  // A count the MLP state network was not made for is refused by name.
  AgentConfig mlp;
  mlp.state_net = "mlp";
  Learner flat(mlp, ObservationSize(3), 24, kVocab, kTokens, 5);
  EXPECT_THROW(flat.ActionsFor(ObservationSize(4)), std::invalid_argument);
}

TEST(Learner, UpdatesMatchThePerParameterUpdateAndLoadItsCheckpoints) {
  UseOneComputeThread();
  AgentConfig config;
  config.learning_rate = 1e-2;  // large steps, so that a mistake shows within a few updates
  config.grad_clip = 0.5;       // and clipping acts
  const int obs_size = ObservationSize(3), num_actions = 3 * 8;
  const std::vector<int32_t> colour_tokens = {3, 4, 5, 6, 7};
  Learner learner(config, obs_size, num_actions, kVocab, kTokens, 6, colour_tokens);
  const QNetworkShape shape{obs_size, num_actions, kVocab, kTokens, colour_tokens};
  ReferenceLearner reference(config, shape, learner.Serialize());
  const Batch probe = BlocksBatch(16, 100);
  ExpectNear(Q(learner, probe), reference.Q(probe));

  for (uint32_t step = 0; step < 6; ++step) {
    const Batch batch = BlocksBatch(32, step);
    learner.Update(batch);
    reference.Update(batch);
  }
  const std::vector<float> learned = Q(learner, probe);
  ExpectNear(learned, reference.Q(probe));
  // The target followed too: a reference read from the learner's checkpoint has the same target.
  ReferenceLearner reread(config, shape, learner.Serialize());
  for (size_t i = 0; i < reread.target->parameters().size(); ++i) {
    EXPECT_TRUE(torch::allclose(reread.target->parameters()[i], reference.target->parameters()[i], 1e-4, 1e-5)) << i;
  }

  // A checkpoint from before (one Adam state per parameter) loads, and training goes on alike.
  Learner restored(config, obs_size, num_actions, kVocab, kTokens, 99, colour_tokens);
  restored.Deserialize(reference.PerParameterCheckpoint(6));
  EXPECT_EQ(restored.updates(), 6);
  const Batch next = BlocksBatch(32, 50);
  restored.Update(next);
  reference.Update(next);
  ExpectNear(Q(restored, probe), reference.Q(probe));
  EXPECT_NE(Q(restored, probe), learned);
}

}  // namespace
}  // namespace higher
