// The hindsight core passes stable-baselines3's own HER acceptance test, and plain DQN does not.
#include "agent/bit_flip_her.h"

#include <gtest/gtest.h>

#include "agent/learner.h"

namespace higher {
namespace {

TEST(BitFlipHer, SolvesTenBitsWithHindsightAndNotWithout) {
  UseOneComputeThread();
  BitFlipHerOptions options;  // SB3's setting: 10 bits, 5,000 env steps, seed 0
  const BitFlipHerResult with = TrainBitFlipHer(options);
  EXPECT_GT(with.training_success, 0.90);
  EXPECT_GT(with.greedy_success, 0.90);

  options.relabel = false;
  const BitFlipHerResult without = TrainBitFlipHer(options);
  EXPECT_LT(without.training_success, 0.20);
  EXPECT_LT(without.greedy_success, 0.20);
}

}  // namespace
}  // namespace higher
