// A training batch as plain arrays: what the replay buffer fills and the learner consumes.
#pragma once

#include <cstdint>
#include <vector>

namespace higher {

struct Batch {
  int size = 0;
  int observation_size = 0;
  int token_length = 0;             // ids per row (rows padded with 0)
  std::vector<float> observations;  // size x observation_size
  std::vector<float> next_observations;
  std::vector<int32_t> tokens;      // size x token_length
  std::vector<int32_t> lengths;     // instruction lengths, BOS and EOS included
  std::vector<int64_t> actions;
  std::vector<float> returns;       // n-step discounted reward sum
  std::vector<float> discounts;     // gamma^n, or 0 where the episode terminated
  // 1 where the row's goal is reached later in its episode (its own instruction in a successful
  // episode, or a hindsight goal of a later state): the rows behaviour cloning imitates.
  std::vector<float> imitable;
  int relabelled = 0;               // rows whose goal was replaced

  void Resize(int rows, int obs_size, int tokens_per_row) {
    size = rows;
    observation_size = obs_size;
    token_length = tokens_per_row;
    observations.resize(static_cast<size_t>(rows) * obs_size);
    next_observations.resize(static_cast<size_t>(rows) * obs_size);
    tokens.assign(static_cast<size_t>(rows) * tokens_per_row, 0);
    lengths.resize(rows);
    actions.resize(rows);
    returns.resize(rows);
    discounts.resize(rows);
    imitable.resize(rows);
    relabelled = 0;
  }
};

}  // namespace higher
