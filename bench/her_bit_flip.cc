// The HER acceptance benchmark stable-baselines3 uses for its own HER (tests/test_her.py,
// test_performance_her): DQN on 10-bit bit flipping, goal strategy future with k = 5, two
// environments, two gradient steps per vector step, batch 32, 5,000 env steps, epsilon
// 1 -> 0.02 over the first 10%, hard target copy every 500 updates; SB3 asserts > 0.90 training
// success. Prints JSON per seed: the training success of the last 50 episodes and the greedy
// success on 100 fresh episodes, with and without relabelling. Defaults are the project's
// network (flat encoder, FiLM, dueling, double DQN) at lr 1e-3, gamma 0.98.
//   ./build/bench_her_bit_flip --seeds 3
#include <CLI/CLI.hpp>

#include <deque>
#include <iostream>
#include <numeric>

#include "agent/learner.h"
#include "agent/replay.h"
#include "envs/bit_flip.h"

namespace higher {
namespace {

struct Options {
  int bits = 10;
  int steps = 5000;
  double learning_rate = 1e-3;
  int target_every = 500;
  double gamma = 0.98;
  bool gru_encoder = false;
  bool no_film = false;
  bool no_dueling = false;
  bool no_double = false;
  int hidden = 64;
  uint64_t seed = 0;
};

// Hindsight for bit flipping: the goal is the bit string of the goal state.
class BitFlipRelabel : public RelabelSource {
 public:
  explicit BitFlipRelabel(int bits) : bits_(bits), tokens_(bits + 2) {}
  bool Choose(const EpisodeView& episode, int, int goal_state, std::mt19937_64&, HindsightGoal* goal) override {
    BitFlipEnv::StateTokens(episode.state(goal_state), bits_, tokens_.data());
    goal->tokens = tokens_.data();
    goal->token_count = bits_ + 2;
    goal->goal_state = goal_state;
    return true;
  }
  bool Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) override {
    return std::equal(episode.state(state), episode.state(state) + bits_, episode.state(goal.goal_state));
  }

 private:
  int bits_;
  std::vector<int32_t> tokens_;
};

struct Result {
  double training_success = 0;  // last 50 training episodes
  double greedy_success = 0;    // 100 fresh episodes, no exploration
};

Result Train(const Options& o, bool relabel) {
  AgentConfig config;
  config.state_net = "mlp";  // bit vectors, not block slots
  config.embedding_dim = 16;
  config.hidden = o.hidden;
  config.film = !o.no_film;
  config.dueling = !o.no_dueling;
  config.double_dqn = !o.no_double;
  config.encoder = o.gru_encoder ? "gru" : "flat";
  config.learning_rate = o.learning_rate;
  config.gamma = o.gamma;
  config.batch_size = 32;
  config.target_update = TargetUpdate::kHard;
  config.target_every = o.target_every;
  config.success_reward = 0;  // the env's rewards: 0 on success, -1 per other step
  config.step_reward = -1;
  const int tokens = o.bits + 2;
  Learner learner(config, o.bits, o.bits, BitFlipEnv::kVocabSize, tokens, o.seed);
  ReplayBuffer replay(100000, o.bits, tokens);
  BitFlipRelabel source(o.bits);
  SampleOptions sample;
  sample.batch_size = config.batch_size;
  sample.strategy = GoalStrategy::kFuture;
  sample.relabel_k = 5;
  sample.gamma = config.gamma;
  sample.success_reward = 0;
  sample.step_reward = -1;

  constexpr int kEnvs = 2;
  constexpr int kLearningStarts = 100;
  const int exploration_steps = std::max(1, o.steps / 10);
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<BitFlipEnv> envs(kEnvs, BitFlipEnv(o.bits));
  std::vector<std::vector<float>> states(kEnvs);
  std::vector<std::vector<int>> actions(kEnvs);
  std::vector<std::vector<float>> rewards(kEnvs);
  std::vector<std::vector<int32_t>> goals(kEnvs, std::vector<int32_t>(tokens));
  uint64_t episode_seed = o.seed * 1000;
  for (int e = 0; e < kEnvs; ++e) {
    states[e].resize(o.bits);
    envs[e].Reset(episode_seed++, states[e].data());
    envs[e].GoalTokens(goals[e].data());
  }
  std::deque<int> recent;
  Batch batch;
  const int32_t length = tokens;
  for (int step = 0; step < o.steps; step += kEnvs) {
    const double epsilon = std::max(0.02, 1.0 - 0.98 * step / exploration_steps);
    for (int e = 0; e < kEnvs; ++e) {
      // Epsilon-greedy on the current state, then store finished episodes.
      int action;
      if (unit(rng) < epsilon) {
        action = static_cast<int>(rng() % o.bits);
      } else {
        learner.GreedyActions(states[e].data() + states[e].size() - o.bits, goals[e].data(), &length, 1, tokens,
                              &action);
      }
      states[e].resize(states[e].size() + o.bits);
      StepResult result;
      envs[e].Step(action, states[e].data() + states[e].size() - o.bits, &result);
      actions[e].push_back(action);
      rewards[e].push_back(result.reward);
      if (result.terminated || result.truncated) {
        replay.Add(states[e].data(), static_cast<int>(actions[e].size()), actions[e].data(), rewards[e].data(),
                   result.terminated, goals[e].data(), tokens);
        recent.push_back(result.terminated ? 1 : 0);
        if (recent.size() > 50) recent.pop_front();
        states[e].assign(o.bits, 0);
        actions[e].clear();
        rewards[e].clear();
        envs[e].Reset(episode_seed++, states[e].data());
        envs[e].GoalTokens(goals[e].data());
      }
    }
    if (step >= kLearningStarts) {
      for (int g = 0; g < 2; ++g) {
        replay.Sample(sample, relabel ? &source : nullptr, rng, &batch);
        learner.Update(batch);
      }
    }
  }

  // Greedy success on fresh episodes.
  Result result;
  result.training_success = recent.empty() ? 0 : std::accumulate(recent.begin(), recent.end(), 0.0) / recent.size();
  int wins = 0;
  for (int e = 0; e < 100; ++e) {
    BitFlipEnv env(o.bits);
    std::vector<float> observation(o.bits);
    std::vector<int32_t> goal(tokens);
    env.Reset(1000000 + e, observation.data());
    env.GoalTokens(goal.data());
    StepResult step;
    do {
      int action;
      learner.GreedyActions(observation.data(), goal.data(), &length, 1, tokens, &action);
      env.Step(action, observation.data(), &step);
    } while (!step.terminated && !step.truncated);
    wins += step.terminated ? 1 : 0;
  }
  result.greedy_success = wins / 100.0;
  return result;
}

}  // namespace
}  // namespace higher

int main(int argc, char** argv) {
  higher::Options options;
  CLI::App app{"HER acceptance benchmark on bit flipping (prints JSON)"};
  app.add_option("--bits", options.bits, "Bits")->check(CLI::Range(2, 40));
  app.add_option("--steps", options.steps, "Env steps")->check(CLI::Range(200, 10000000));
  app.add_option("--lr", options.learning_rate, "Adam learning rate");
  app.add_option("--target-every", options.target_every, "Hard target copy period (updates)");
  app.add_option("--gamma", options.gamma, "Discount");
  app.add_flag("--gru-encoder", options.gru_encoder, "GRU goal encoder instead of the flat one");
  app.add_flag("--no-film", options.no_film, "No FiLM: the goal code only beside the state");
  app.add_flag("--no-dueling", options.no_dueling, "Plain Q head");
  app.add_flag("--no-double", options.no_double, "Plain DQN targets");
  app.add_option("--hidden", options.hidden, "State layer width");
  int seeds = 1;
  app.add_option("--seed", options.seed, "First seed");
  app.add_option("--seeds", seeds, "Seeds to run (seed, seed + 1, ...)")->check(CLI::Range(1, 100));
  CLI11_PARSE(app, argc, argv);
  higher::UseOneComputeThread();
  std::cout << "{\"bits\": " << options.bits << ", \"steps\": " << options.steps << ", \"runs\": [";
  for (int s = 0; s < seeds; ++s) {
    higher::Options run = options;
    run.seed = options.seed + s;
    const higher::Result with = higher::Train(run, true);
    const higher::Result without = higher::Train(run, false);
    std::cout << (s > 0 ? ", " : "") << "{\"seed\": " << run.seed << ", \"her\": {\"training_success_last50\": "
              << with.training_success << ", \"greedy_success\": " << with.greedy_success
              << "}, \"no_relabel\": {\"training_success_last50\": " << without.training_success
              << ", \"greedy_success\": " << without.greedy_success << "}}";
  }
  std::cout << "]}\n";
  return 0;
}
