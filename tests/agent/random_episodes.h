// Random-policy block-world episodes stored in a replay buffer, for relabelling tests.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "agent/replay.h"
#include "envs/block_world.h"
#include "envs/language.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// Episodes 0 .. count-1 of the world (each reset with its index as the seed), pushed at random
// from `rng` until they end, each stored with its instruction; returns their ids.
inline std::vector<int64_t> AddRandomEpisodes(BlockWorld& world, const Tokenizer& tokenizer, int count,
                                              std::mt19937_64& rng, ReplayBuffer* replay) {
  std::vector<int64_t> ids;
  for (int episode = 0; episode < count; ++episode) {
    std::vector<float> states(world.observation_size());
    world.Reset(episode, states.data());
    std::vector<int> actions;
    std::vector<float> rewards;
    StepResult result;
    do {
      actions.push_back(static_cast<int>(rng() % world.num_actions()));
      states.resize(states.size() + world.observation_size());
      world.Step(actions.back(), states.data() + states.size() - world.observation_size(), &result);
      rewards.push_back(result.reward);
    } while (!result.terminated && !result.truncated);
    std::vector<int32_t> tokens(tokenizer.max_length());
    const int instruction_count = tokenizer.EncodePadded(Describe(world.goal()), tokens.data());
    ids.push_back(replay->Add(states.data(), static_cast<int>(actions.size()), actions.data(), rewards.data(),
                              result.terminated, tokens.data(), instruction_count));
  }
  return ids;
}

}  // namespace higher
