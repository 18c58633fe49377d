#include "agent/bit_flip_her.h"

#include <algorithm>
#include <deque>
#include <numeric>
#include <random>
#include <vector>

#include "agent/learner.h"
#include "agent/replay.h"
#include "envs/bit_flip.h"

namespace higher {
namespace {

constexpr int kEnvs = 2;                  // SB3's test steps two environments
constexpr int kLearningStarts = 100;      // env steps before the first update (SB3's)
constexpr int kRecentEpisodes = 50;       // window of the training success SB3 asserts on
constexpr int kGreedyEpisodes = 100;      // fresh episodes of the greedy check
constexpr uint64_t kGreedySeeds = 1000000;  // their seeds, apart from training's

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

// One episode under way in one environment.
struct Rollout {
  BitFlipEnv env;
  std::vector<float> states;
  std::vector<int> actions;
  std::vector<float> rewards;
  std::vector<int32_t> goal;
};

// The project's network and learner with SB3's settings and the env's -1/0 rewards.
AgentConfig BitFlipAgentConfig(const BitFlipHerOptions& o) {
  AgentConfig config;
  config.state_net = "mlp";  // bit vectors, not block slots
  config.embedding_dim = 16;
  config.hidden = o.hidden;
  config.film = o.film;
  config.dueling = o.dueling;
  config.double_dqn = o.double_dqn;
  config.encoder = o.gru_encoder ? "gru" : "flat";
  config.learning_rate = o.learning_rate;
  config.gamma = o.gamma;
  config.batch_size = 32;
  config.target_update = TargetUpdate::kHard;
  config.target_every = o.target_every;
  config.success_reward = 0;
  config.step_reward = -1;
  return config;
}

// Greedy success on fresh episodes, seeded apart from training's.
double GreedySuccess(Learner& learner, int bits) {
  const int tokens = bits + 2;
  int wins = 0;
  for (int e = 0; e < kGreedyEpisodes; ++e) {
    BitFlipEnv env(bits);
    std::vector<float> observation(bits);
    std::vector<int32_t> goal(tokens);
    env.Reset(kGreedySeeds + e, observation.data());
    env.GoalTokens(goal.data());
    StepResult step;
    do {
      int action;
      learner.GreedyActions(observation.data(), goal.data(), &tokens, 1, tokens, &action);
      env.Step(action, observation.data(), &step);
    } while (!step.terminated && !step.truncated);
    wins += step.terminated ? 1 : 0;
  }
  return static_cast<double>(wins) / kGreedyEpisodes;
}

}  // namespace

BitFlipHerResult TrainBitFlipHer(const BitFlipHerOptions& o) {
  const AgentConfig config = BitFlipAgentConfig(o);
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

  // Two environments, each with its episode under way.
  const int exploration_steps = std::max(1, o.steps / 10);
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(0, 1);
  uint64_t episode_seed = o.seed * 1000;
  std::vector<Rollout> rollouts(kEnvs, Rollout{BitFlipEnv(o.bits), {}, {}, {}, std::vector<int32_t>(tokens)});
  auto begin_episode = [&](Rollout& r) {
    r.states.assign(o.bits, 0);
    r.actions.clear();
    r.rewards.clear();
    r.env.Reset(episode_seed++, r.states.data());
    r.env.GoalTokens(r.goal.data());
  };
  for (Rollout& r : rollouts) begin_episode(r);

  // Collect with epsilon-greedy, store finished episodes, then one update per env step.
  std::deque<int> recent;
  int episodes = 0;
  Batch batch;
  for (int step = 0; step < o.steps; step += kEnvs) {
    const double epsilon = std::max(0.02, 1.0 - 0.98 * step / exploration_steps);
    for (Rollout& r : rollouts) {
      int action;
      if (unit(rng) < epsilon) {
        action = static_cast<int>(rng() % o.bits);
      } else {
        learner.GreedyActions(r.states.data() + r.states.size() - o.bits, r.goal.data(), &tokens, 1, tokens,
                              &action);
      }
      r.states.resize(r.states.size() + o.bits);
      StepResult result;
      r.env.Step(action, r.states.data() + r.states.size() - o.bits, &result);
      r.actions.push_back(action);
      r.rewards.push_back(result.reward);
      if (!result.terminated && !result.truncated) continue;
      replay.Add(r.states.data(), static_cast<int>(r.actions.size()), r.actions.data(), r.rewards.data(),
                 result.terminated, r.goal.data(), tokens);
      recent.push_back(result.terminated ? 1 : 0);
      if (recent.size() > kRecentEpisodes) recent.pop_front();
      ++episodes;
      begin_episode(r);
    }
    if (step < kLearningStarts) continue;
    for (int g = 0; g < kEnvs; ++g) {
      replay.Sample(sample, o.relabel ? &source : nullptr, rng, &batch);
      learner.Update(batch);
    }
  }

  BitFlipHerResult result;
  result.episodes = episodes;
  result.training_success = recent.empty() ? 0 : std::accumulate(recent.begin(), recent.end(), 0.0) / recent.size();
  result.greedy_success = GreedySuccess(learner, o.bits);
  return result;
}

}  // namespace higher
