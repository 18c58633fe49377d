// The goal decoder (models.cc's GeneratorNetImpl with decoder "goal": its Encode and GoalLogits)
// as BLAS products and plain loops, forward and backward, with its training loss. In torch a
// training step of this small network spent more time on per-operation work than on its
// products (docs/performance.md); here it is a few dozen products on buffers that are reused.
// The arithmetic is GeneratorNetImpl's, checked against it (tests/instruction_gen/
// goal_kernel_test.cc). No torch in this file: the generator hands it pointers into its
// parameters and their gradients.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "envs/goal.h"

namespace higher {

// The network's parameters (torch Linear layers: weight [out, in], bias [out]).
enum GoalTensor {
  kEncoder2Weight, kEncoder2Bias,            // [H, H]: the pooled block codes -> the scene's code
  kBlock1Weight, kBlock1Bias,                // [H, 3 * kFloatsPerBlock]: a block in both states and its change
  kBlock2Weight, kBlock2Bias,                // [H, H]
  kRelationHead1Weight, kRelationHead1Bias,  // [H, 2H]: a pair's code beside the scene's
  kRelationHead2Weight, kRelationHead2Bias,  // [kNumRelations + 1, H]
  kRegionHead1Weight, kRegionHead1Bias,      // [H, 2H]: a block's code beside the scene's
  kRegionHead2Weight, kRegionHead2Bias,      // [kNumRegions, H]
  kNothingWeight, kNothingBias,              // [1, H], with describe_nothing (else absent)
  kPair1Weight, kPair1Bias,                  // [H, pair_input()]: an ordered pair's geometry and colours
  kPair2Weight, kPair2Bias,                  // [H, H]
  kNumGoalTensors
};
// Pair inputs per state with pair_geometry: the offset (2), its length, its direction (2); at the
// block inputs' scale (metres x position_scale). Without it, the offset alone.
constexpr int kPairGeometry = 5;
// Below this (scaled) length a direction is noise; blocks are never this close (5 cm cubes).
constexpr float kMinPairDistance = 1e-3f;
// Scores per ordered pair: one per relation of the first block to the second, then "near".
constexpr int kScoresPerPair = kNumRelations + 1;

using GoalWeights = std::array<const float*, kNumGoalTensors>;  // nullptr for an absent one
using GoalGradients = std::array<float*, kNumGoalTensors>;

struct GoalLayout {
  int hidden = 0;                // H
  bool pair_geometry = true;     // pair inputs: offset, length and direction (else the offset)
  bool describe_nothing = true;  // a last score, "nothing was achieved"
  float position_scale = 1;      // what the blocks' positions are multiplied by (colours are not)

  int pair_input() const;
  // Scores of a scene of n blocks: per ordered pair its relations and "near", per block its
  // regions, then "nothing" (GoalCandidates' order).
  int candidates(int num_blocks) const;
};

// One forward of rows of one block count, kept for the backward. Buffers keep their capacity.
struct GoalForward {
  int rows = 0, blocks = 0, pairs = 0, candidates = 0;
  std::vector<float> block_input;                   // [rows * n, 3F]: start, state and change
  std::vector<float> block_hidden, block_codes;     // [rows * n, H], after relu
  std::vector<float> pooled;                        // [rows, H]: max over the blocks
  std::vector<int32_t> pooled_block;                // [rows, H]: which block gave it
  std::vector<float> scene;                         // [rows, H], after tanh
  std::vector<float> pair_input;                    // [rows * P, pair_input]
  std::vector<float> pair_hidden, pair_codes;       // [rows * P, H], after relu
  std::vector<float> relation_shared, region_shared;  // [rows, H]: the scene's half of each head's first layer
  std::vector<float> relation_hidden;               // [rows * P, H], after relu
  std::vector<float> region_hidden;                 // [rows * n, H], after relu
  std::vector<float> relation_scores, region_scores;  // [rows * P, S] and [rows * n, R]
  std::vector<float> logits;                        // [rows, candidates]
};

// Scratch for the backward (kept between calls).
struct GoalScratch {
  std::vector<float> d_relation_scores, d_region_scores, d_nothing;
  std::vector<float> d_relation_hidden, d_region_hidden, d_relation_shared, d_region_shared;
  std::vector<float> d_scene, d_pooled, d_pair_codes, d_pair_hidden, d_block_codes, d_block_hidden;
};

// Scores [rows, candidates] into forward->logits for rows of `row_size` floats (one block count)
// of start and end states.
void GoalScores(const GoalLayout& layout, const GoalWeights& weights, const float* starts, const float* states,
                int rows, int row_size, GoalForward* forward);

// The training loss of the forward's rows: per row whose `targets` [rows, candidates] (1 where a
// candidate says its instruction) are not all 0, log of the sum of all scores' exp less that of
// its targets'. Returns their sum, and sets d_logits [rows, candidates] to its gradient times
// `scale` (0 on rows with no target).
double GoalLossGradient(const GoalForward& forward, const uint8_t* targets, float scale, std::vector<float>* d_logits);

// Adds to `grads` the gradient of sum(d_logits * logits) over the parameters, for the forward.
void GoalBackward(const GoalLayout& layout, const GoalWeights& weights, const GoalForward& forward,
                  const float* d_logits, GoalScratch* scratch, const GoalGradients& grads);

}  // namespace higher
