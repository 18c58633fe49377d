// Timing of one learner update against the bare libtorch work of the same shapes, for
// `higher bench all` (docs/performance.md). No torch in this header.
#pragma once

#include <cstdint>
#include <vector>

#include "agent/batch.h"
#include "agent/config.h"

namespace higher {

// Median seconds per update over rounds that alternate the three loops.
struct LearnerTiming {
  double update_s = 0;      // Learner::Update on the batch
  double raw_step_s = 0;    // bare: the network's forward, Huber loss, backward, Adam, on tensors made once
  double raw_dqn_s = 0;     // raw_step plus the double-DQN target's no-grad forwards (target net, online argmax)
  // The physical limit: the update's matrix-product arithmetic (the online forward, a backward
  // of twice its products, and the two no-grad forwards of double DQN), and this core's rate
  // on a bare 512x512 matrix product, measured in the same rounds.
  double update_flops = 0;
  double peak_flops_per_s = 0;
  // Acting: one greedy forward of the online network for config.num_envs observations (what
  // the actor computes per step of its worlds).
  double act_s = 0;
  int act_rows = 0;  // min(num_envs, batch size)
};

LearnerTiming TimeLearner(const AgentConfig& config, int observation_size, int num_actions, int vocab_size,
                          int token_length, const std::vector<int32_t>& colour_tokens, const Batch& batch,
                          int rounds, int updates_per_round);

}  // namespace higher
