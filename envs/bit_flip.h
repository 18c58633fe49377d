// The bit-flipping environment (Andrychowicz et al. 2017), the acceptance test of a HER
// implementation: n bits, a target bit string, each action flips one bit; terminated when the
// bits equal the target (reward 0), else reward −1 (SB3's convention: a unit action gap per
// step of distance, where 0/1 rewards leave gaps of gamma^d), truncated after n steps. The target is given
// to the agent as tokens, like an instruction: BOS, one token per bit, EOS.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "envs/block_world.h"

namespace higher {

class BitFlipEnv {
 public:
  static constexpr int kZeroToken = 4;  // token ids of bits 0 and 1 (0-3: pad, unk, bos, eos)
  static constexpr int kVocabSize = 6;

  explicit BitFlipEnv(int bits = 10) : bits_(bits), state_(bits), goal_(bits) {}

  int observation_size() const { return bits_; }
  int num_actions() const { return bits_; }
  int token_count() const { return bits_ + 2; }

  // Random start and target (different), from the seed.
  void Reset(uint64_t seed, float* observation);
  void Step(int action, float* observation, StepResult* result);
  // The target as tokens (token_count() ids); also what any state means as a goal.
  void GoalTokens(int32_t* tokens) const { StateTokens(goal_.data(), bits_, tokens); }
  static void StateTokens(const float* bits, int n, int32_t* tokens);

 private:
  int bits_;
  int steps_ = 0;
  std::vector<float> state_, goal_;
};

}  // namespace higher
