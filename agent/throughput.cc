#include "agent/throughput.h"

#include <algorithm>
#include <chrono>

#include "agent/learner.h"
#include "agent/q_network.h"

namespace higher {
namespace {

using Clock = std::chrono::steady_clock;

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : (values[n / 2 - 1] + values[n / 2]) / 2;
}

}  // namespace

LearnerTiming TimeLearner(const AgentConfig& config, int observation_size, int num_actions, int vocab_size,
                          int token_length, const std::vector<int32_t>& colour_tokens, const Batch& batch,
                          int rounds, int updates_per_round) {
  // The project's learner, and the same networks driven by bare libtorch calls.
  Learner learner(config, observation_size, num_actions, vocab_size, token_length, 0, colour_tokens);
  const QNetworkShape shape{observation_size, num_actions, vocab_size, token_length, colour_tokens};
  QNetwork online(config, shape), target(config, shape);
  for (auto& parameter : target->parameters()) parameter.set_requires_grad(false);
  torch::optim::Adam adam(online->parameters(), torch::optim::AdamOptions(config.learning_rate));

  // The batch as tensors, made once (the raw loops do no conversion).
  const int n = batch.size;
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(batch.observations.data()), {n, observation_size}).clone();
  const torch::Tensor next_obs =
      torch::from_blob(const_cast<float*>(batch.next_observations.data()), {n, observation_size}).clone();
  torch::Tensor lengths;
  const torch::Tensor tokens = InstructionTokens(batch.tokens.data(), batch.lengths.data(), n, token_length, &lengths);
  const torch::Tensor actions = torch::from_blob(const_cast<int64_t*>(batch.actions.data()), {n, 1}, torch::kInt64).clone();
  const torch::Tensor returns = torch::from_blob(const_cast<float*>(batch.returns.data()), {n}).clone();

  // One bare update; with_target adds the target's forwards, as double DQN needs.
  auto raw_update = [&](bool with_target) {
    const InstructionCode code = online->EncodeInstruction(tokens, lengths);
    torch::Tensor goal = returns;
    if (with_target) {
      torch::NoGradGuard no_grad;
      const torch::Tensor next_action = online->Head(next_obs, code.Detached()).argmax(1, true);
      goal = returns + config.gamma * target->forward(next_obs, tokens, lengths).gather(1, next_action).squeeze(1);
    }
    const torch::Tensor q = online->Head(obs, code).gather(1, actions).squeeze(1);
    const torch::Tensor loss = torch::nn::functional::huber_loss(q, goal);
    adam.zero_grad();
    loss.backward();
    adam.step();
  };

  // The peak: a bare matrix product large enough to run at this core's full rate.
  constexpr int kPeakSide = 512;
  const torch::Tensor left = torch::rand({kPeakSide, kPeakSide}), right = torch::rand({kPeakSide, kPeakSide});
  const double peak_flops = 2.0 * kPeakSide * kPeakSide * kPeakSide;

  // Alternating rounds, so that machine noise hits the five loops alike.
  std::vector<double> update, raw_step, raw_dqn, peak, act;
  const int acting_rows = std::min(config.num_envs, n);
  std::vector<int> greedy(acting_rows);
  for (int round = 0; round <= rounds; ++round) {
    auto start = Clock::now();
    for (int i = 0; i < updates_per_round; ++i) learner.Update(batch);
    const double u = std::chrono::duration<double>(Clock::now() - start).count() / updates_per_round;
    start = Clock::now();
    for (int i = 0; i < updates_per_round; ++i) raw_update(false);
    const double s = std::chrono::duration<double>(Clock::now() - start).count() / updates_per_round;
    start = Clock::now();
    for (int i = 0; i < updates_per_round; ++i) raw_update(true);
    const double d = std::chrono::duration<double>(Clock::now() - start).count() / updates_per_round;
    start = Clock::now();
    for (int i = 0; i < updates_per_round; ++i) torch::mm(left, right);
    const double p = std::chrono::duration<double>(Clock::now() - start).count() / updates_per_round;
    start = Clock::now();
    for (int i = 0; i < updates_per_round; ++i) {
      learner.GreedyActions(batch.observations.data(), batch.tokens.data(), batch.lengths.data(), acting_rows,
                            token_length, greedy.data());
    }
    const double a = std::chrono::duration<double>(Clock::now() - start).count() / updates_per_round;
    if (round == 0) continue;  // warm-up
    update.push_back(u);
    raw_step.push_back(s);
    raw_dqn.push_back(d);
    peak.push_back(peak_flops / p);
    act.push_back(a);
  }
  LearnerTiming timing{Median(update), Median(raw_step), Median(raw_dqn)};
  const double forward = online->ForwardMatmulFlops(n, tokens.size(1));
  timing.update_flops = 3 * forward + 2 * forward;  // forward and backward, then the two no-grad forwards
  timing.peak_flops_per_s = Median(peak);
  timing.act_s = Median(act);
  timing.act_rows = acting_rows;
  return timing;
}

}  // namespace higher
