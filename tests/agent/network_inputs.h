// Random inputs for the Q-network's equivalence tests (q_network_test, blocks_kernel_test).
#pragma once

#include <torch/torch.h>

#include "agent/q_network.h"
#include "envs/goal.h"

namespace higher {

constexpr int kBlocks = 3, kDirections = 8, kTokens = 10, kVocab = 16;
inline const std::vector<int32_t> kColourTokens = {3, 4, 5, 6, 7};  // stand-ins for the colour words' ids

inline QNetworkShape BlocksShape() {
  return {ObservationSize(kBlocks), kBlocks * kDirections, kVocab, kTokens, kColourTokens};
}

// Random world-like observations, and instructions of 3 to 7 tokens padded with 0 to the
// batch's longest (as the learner trims them).
inline void RandomInputs(int rows, torch::Tensor* observations, torch::Tensor* tokens, torch::Tensor* lengths) {
  torch::manual_seed(7);
  *observations = torch::rand({rows, ObservationSize(kBlocks)}) - 0.5;
  // Colour floats one-hot, as the world writes them.
  for (int slot = 0; slot < kBlocks; ++slot) {
    const torch::Tensor colour = torch::randint(0, kNumColors, {rows}, torch::kInt64);
    observations->narrow(1, slot * kFloatsPerBlock + 2, kNumColors).copy_(torch::nn::functional::one_hot(colour, kNumColors));
  }
  *lengths = torch::randint(3, 8, {rows}, torch::kInt64);
  *tokens = torch::randint(1, kVocab, {rows, 7}, torch::kInt64);
  *tokens = tokens->masked_fill(torch::arange(7).unsqueeze(0) >= lengths->unsqueeze(1), 0);
}

}  // namespace higher
