#include "envs/bit_flip.h"

#include <algorithm>

namespace higher {

void BitFlipEnv::Reset(uint64_t seed, float* observation) {
  std::mt19937_64 rng(seed);
  do {
    for (int i = 0; i < bits_; ++i) {
      state_[i] = static_cast<float>(rng() & 1);
      goal_[i] = static_cast<float>(rng() & 1);
    }
  } while (state_ == goal_);
  steps_ = 0;
  std::copy(state_.begin(), state_.end(), observation);
}

void BitFlipEnv::Step(int action, float* observation, StepResult* result) {
  state_[action] = 1 - state_[action];
  ++steps_;
  std::copy(state_.begin(), state_.end(), observation);
  result->terminated = state_ == goal_;
  result->truncated = !result->terminated && steps_ >= bits_;
  result->reward = result->terminated ? 0.0f : -1.0f;
  result->physics_steps = 0;
}

void BitFlipEnv::StateTokens(const float* bits, int n, int32_t* tokens) {
  tokens[0] = 2;  // BOS
  for (int i = 0; i < n; ++i) tokens[1 + i] = kZeroToken + (bits[i] > 0.5f ? 1 : 0);
  tokens[n + 1] = 3;  // EOS
}

}  // namespace higher
