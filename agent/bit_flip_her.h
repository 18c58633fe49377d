// DQN + HER on bit flipping: the acceptance check of the hindsight core, as stable-baselines3
// runs it for its own HER (tests/test_her.py, test_performance_her): two environments, one
// gradient step per env step, batch 32, goal strategy future with k = 5, epsilon 1 -> 0.02 over
// the first 10% of the steps, hard target copies; SB3 asserts > 0.90 training success over the
// last 50 episodes after 5,000 env steps on 10 bits. The goal reaches the network as tokens,
// through the project's own Q-network (flat encoder, FiLM, dueling, double DQN).
#pragma once

#include <cstdint>

namespace higher {

struct BitFlipHerOptions {
  int bits = 10;
  int steps = 5000;             // env steps, over both environments
  double learning_rate = 5e-4;  // SB3's
  int target_every = 500;       // hard target copy period in updates (SB3's)
  double gamma = 0.98;          // SB3's
  // State layer width: at 5,000 steps, training success 1.00/1.00/0.98 (seeds 0-2) against
  // 0.96/0.88/0.80 with 64 (docs/agent.md)
  int hidden = 128;
  bool relabel = true;          // false: plain DQN, which must not solve it
  bool gru_encoder = false;     // GRU goal encoder instead of the flat one
  bool film = true;
  bool dueling = true;
  bool double_dqn = true;
  uint64_t seed = 0;
};

struct BitFlipHerResult {
  double training_success = 0;  // the last 50 training episodes (epsilon-greedy)
  double greedy_success = 0;    // 100 fresh episodes, no exploration
  int episodes = 0;             // training episodes finished
};

BitFlipHerResult TrainBitFlipHer(const BitFlipHerOptions& options);

}  // namespace higher
