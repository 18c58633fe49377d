// The learners for datasets (agent.loss): conservative Q-learning's term and behaviour cloning.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "agent/learner.h"
#include "agent/replay.h"
#include "network_inputs.h"

namespace higher {
namespace {

// A batch of world-like rows (network_inputs.h) with rewards, discounts and actions.
Batch WorldBatch(int rows) {
  torch::Tensor observations, next_observations, tokens, lengths;
  RandomInputs(rows, &observations, &tokens, &lengths);
  next_observations = observations + 0.05 * torch::randn(observations.sizes());
  Batch batch;
  batch.Resize(rows, ObservationSize(kBlocks), kTokens);
  std::copy_n(observations.contiguous().data_ptr<float>(), batch.observations.size(), batch.observations.data());
  std::copy_n(next_observations.contiguous().data_ptr<float>(), batch.next_observations.size(), batch.next_observations.data());
  for (int b = 0; b < rows; ++b) {
    const int length = static_cast<int>(lengths[b].item<int64_t>());
    for (int t = 0; t < length; ++t) batch.tokens[b * kTokens + t] = static_cast<int32_t>(tokens[b][t].item<int64_t>());
    batch.lengths[b] = length;
    batch.actions[b] = (b * 7) % (kBlocks * kDirections);
    batch.returns[b] = b % 3 == 0 ? 1.0f : 0.0f;
    batch.discounts[b] = b % 3 == 0 ? 0.0f : 0.5f;
    batch.imitable[b] = b % 2 == 0 ? 1.0f : 0.0f;
  }
  return batch;
}

AgentConfig ConfigFor(const std::string& state_net, const std::string& loss) {
  AgentConfig config;
  config.state_net = state_net;
  config.loss = loss;
  config.cql_weight = 2.0;
  config.double_dqn = false;  // the target then does not move with the online weights
  config.huber_delta = 100;   // quadratic: no kink near the batch's errors
  return config;
}

// (loss(w + h e_i) - loss(w - h e_i)) / 2h.
double CentralDifference(Learner* learner, const std::vector<float>& weights, const Batch& batch, size_t i, float h) {
  std::vector<float> unused, moved = weights;
  moved[i] = weights[i] + h;
  learner->SetOnlineWeights(moved);
  const double up = learner->LossAndGradient(batch, &unused).loss;
  moved[i] = weights[i] - h;
  learner->SetOnlineWeights(moved);
  const double down = learner->LossAndGradient(batch, &unused).loss;
  learner->SetOnlineWeights(weights);
  return (up - down) / (2.0 * h);
}

// The CQL term's gradient (cql's minus dqn's, on the same weights) against finite differences
// of the term (cql's loss minus dqn's), on the parameters it moves most and on random ones; for
// the blocks kernel's update and for torch's autograd (the MLP).
TEST(OfflineLoss, CqlTermGradientMatchesAFiniteDifference) {
  UseOneComputeThread();
  for (const std::string state_net : {"blocks", "mlp"}) {
    SCOPED_TRACE(state_net);
    Learner cql(ConfigFor(state_net, "cql"), ObservationSize(kBlocks), kBlocks * kDirections, kVocab, kTokens, 3, kColourTokens);
    Learner dqn(ConfigFor(state_net, "dqn"), ObservationSize(kBlocks), kBlocks * kDirections, kVocab, kTokens, 3, kColourTokens);
    const Batch batch = WorldBatch(16);
    std::vector<float> cql_gradient, dqn_gradient;
    const double cql_loss = cql.LossAndGradient(batch, &cql_gradient).loss;
    const double dqn_loss = dqn.LossAndGradient(batch, &dqn_gradient).loss;
    // log-sum-exp over 24 actions exceeds any one of them: the term is positive.
    EXPECT_GT(cql_loss, dqn_loss);

    std::vector<float> term(cql_gradient.size());
    for (size_t i = 0; i < term.size(); ++i) term[i] = cql_gradient[i] - dqn_gradient[i];
    std::vector<size_t> order(term.size());
    std::iota(order.begin(), order.end(), 0);
    std::partial_sort(order.begin(), order.begin() + 6, order.end(),
                      [&](size_t a, size_t b) { return std::fabs(term[a]) > std::fabs(term[b]); });
    std::vector<size_t> checked(order.begin(), order.begin() + 6);
    std::mt19937 rng(5);
    for (int k = 0; k < 6; ++k) checked.push_back(std::uniform_int_distribution<size_t>(0, term.size() - 1)(rng));
    ASSERT_GT(std::fabs(term[checked[0]]), 1e-2);

    std::vector<float> weights = cql.Weights();
    weights.resize(term.size());  // the online network's half
    for (const size_t i : checked) {
      const float h = 1e-3f;
      const double numeric = CentralDifference(&cql, weights, batch, i, h) - CentralDifference(&dqn, weights, batch, i, h);
      EXPECT_NEAR(term[i], numeric, 3e-3 + 0.05 * std::fabs(numeric)) << "parameter " << i;
    }
  }
}

// One episode of five pushes, repeated in the buffer: behaviour cloning's loss falls until the
// greedy policy takes the episode's own action at each of its states.
TEST(OfflineLoss, BehaviourCloningRepeatsARepeatedEpisode) {
  UseOneComputeThread();
  constexpr int kSteps = 5;
  torch::Tensor observations, tokens, lengths;
  RandomInputs(kSteps + 1, &observations, &tokens, &lengths);
  const std::vector<float> states(observations.contiguous().data_ptr<float>(),
                                  observations.contiguous().data_ptr<float>() + observations.numel());
  const std::vector<int> actions = {3, 17, 9, 22, 0};
  const std::vector<float> rewards = {0, 0, 0, 0, 1};
  std::vector<int32_t> instruction(kTokens, 0);
  const int length = static_cast<int>(lengths[0].item<int64_t>());
  for (int t = 0; t < length; ++t) instruction[t] = static_cast<int32_t>(tokens[0][t].item<int64_t>());
  ReplayBuffer replay(1000, ObservationSize(kBlocks), kTokens);
  for (int copy = 0; copy < 4; ++copy) replay.Add(states.data(), kSteps, actions.data(), rewards.data(), true, instruction.data(), length);

  AgentConfig config;
  config.loss = "bc";
  config.batch_size = 32;
  Learner learner(config, ObservationSize(kBlocks), kBlocks * kDirections, kVocab, kTokens, 4, kColourTokens);
  SampleOptions sample = SampleOptionsFor(config);
  std::mt19937_64 rng(6);
  Batch batch;
  std::vector<float> losses;
  for (int update = 0; update < 300; ++update) {
    replay.Sample(sample, nullptr, rng, &batch);  // no source: the episode's own instruction, which it reached
    losses.push_back(learner.Update(batch).loss);
  }
  EXPECT_LT(losses.back(), 0.05 * losses.front());

  std::vector<int32_t> rows_tokens, rows_lengths(kSteps, length);
  for (int t = 0; t < kSteps; ++t) rows_tokens.insert(rows_tokens.end(), instruction.begin(), instruction.end());
  std::vector<int> greedy(kSteps);
  learner.GreedyActions(states.data(), rows_tokens.data(), rows_lengths.data(), kSteps, kTokens, greedy.data());
  EXPECT_EQ(greedy, actions);
}

// Only the rows whose goal is reached later in their episode are imitated: a failed episode
// without relabelling gives behaviour cloning nothing.
TEST(OfflineLoss, BehaviourCloningImitatesOnlyReachedGoals) {
  torch::Tensor observations, tokens, lengths;
  RandomInputs(3, &observations, &tokens, &lengths);
  const std::vector<float> states(observations.contiguous().data_ptr<float>(),
                                  observations.contiguous().data_ptr<float>() + observations.numel());
  const std::vector<int> actions = {1, 2};
  const std::vector<float> rewards = {0, 0};
  const std::vector<int32_t> instruction = {1, 5, 2, 0, 0, 0, 0, 0, 0, 0};
  ReplayBuffer replay(100, ObservationSize(kBlocks), kTokens);
  replay.Add(states.data(), 2, actions.data(), rewards.data(), false, instruction.data(), 3);
  SampleOptions sample;
  sample.batch_size = 8;
  std::mt19937_64 rng(1);
  Batch batch;
  replay.Sample(sample, nullptr, rng, &batch);
  EXPECT_EQ(std::accumulate(batch.imitable.begin(), batch.imitable.end(), 0.0f), 0.0f);

  AgentConfig config;
  config.loss = "bc";
  Learner learner(config, ObservationSize(kBlocks), kBlocks * kDirections, kVocab, kTokens, 4, kColourTokens);
  std::vector<float> gradient;
  EXPECT_EQ(learner.LossAndGradient(batch, &gradient).loss, 0.0f);
  EXPECT_TRUE(std::all_of(gradient.begin(), gradient.end(), [](float g) { return g == 0; }));
}

}  // namespace
}  // namespace higher
