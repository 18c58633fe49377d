#include "instruction_gen/goal_kernel.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "agent/kernel_parts.h"
#include "envs/goal.h"

namespace higher {

namespace {

constexpr int kBlockInput = 3 * kFloatsPerBlock;

void Relu(size_t n, float* __restrict x) {
  for (size_t i = 0; i < n; ++i) x[i] = x[i] > 0.0f ? x[i] : 0.0f;
}
// d *= (y > 0): a relu's backward, y its output.
void ReluBackward(size_t n, const float* __restrict y, float* __restrict d) {
  for (size_t i = 0; i < n; ++i) d[i] = y[i] > 0.0f ? d[i] : 0.0f;
}

// Each block's floats in the start, the state and their change, side by side [rows * n, 3F],
// positions scaled; and each ordered pair's geometry in both states and its two colours.
void GoalInputs(const GoalLayout& layout, const float* starts, const float* states, int row_size,
                GoalForward* f) {
  const int n = f->blocks, width = layout.pair_input();
  float* blocks = Sized(f->block_input, static_cast<size_t>(f->rows) * n * kBlockInput);
  float* pairs = Sized(f->pair_input, static_cast<size_t>(f->rows) * f->pairs * width);
  for (int b = 0; b < f->rows; ++b) {
    const float* start = starts + static_cast<size_t>(b) * row_size;
    const float* state = states + static_cast<size_t>(b) * row_size;
    for (int i = 0; i < n; ++i) {
      float* out = blocks + (static_cast<size_t>(b) * n + i) * kBlockInput;
      for (int k = 0; k < kFloatsPerBlock; ++k) {
        const float scale = k < 2 ? layout.position_scale : 1.0f;
        const float a = start[i * kFloatsPerBlock + k] * scale, s = state[i * kFloatsPerBlock + k] * scale;
        out[k] = a, out[kFloatsPerBlock + k] = s, out[2 * kFloatsPerBlock + k] = s - a;
      }
    }
    // Pairs (first, second) in GeneratorNetImpl's order: first-major, second != first.
    float* out = pairs + static_cast<size_t>(b) * f->pairs * width;
    for (int first = 0; first < n; ++first) {
      for (int second = 0; second < n; ++second) {
        if (first == second) continue;
        const float* one = blocks + (static_cast<size_t>(b) * n + first) * kBlockInput;
        const float* other = blocks + (static_cast<size_t>(b) * n + second) * kBlockInput;
        int k = 0;
        for (int part = 0; part < 2; ++part) {  // the start, then the state
          const float dx = one[part * kFloatsPerBlock] - other[part * kFloatsPerBlock];
          const float dy = one[part * kFloatsPerBlock + 1] - other[part * kFloatsPerBlock + 1];
          out[k++] = dx, out[k++] = dy;
          if (!layout.pair_geometry) continue;
          const float length = std::sqrt(dx * dx + dy * dy);
          const float divisor = std::max(length, kMinPairDistance);
          out[k++] = length, out[k++] = dx / divisor, out[k++] = dy / divisor;
        }
        // Both colours, as in the state.
        for (const float* block : {one, other}) {
          for (int c = 0; c < kNumColors; ++c) out[k++] = block[kFloatsPerBlock + 2 + c];
        }
        out += width;
      }
    }
  }
}

// relu(x w^T + b) for `m` rows of width `k` into y [m, out].
void ReluLayer(int m, int out, int k, const float* x, const float* w, const float* b, float* y) {
  Linear(m, out, k, x, k, w, k, b, y, out);
  Relu(static_cast<size_t>(m) * out, y);
}

// A head over `items` codes per row beside the row's scene code: relu of the items' product with
// the first layer's first H columns plus the scene's with the other H and the bias (made once
// per row), then the second layer, into scores [rows * items, outputs].
void Head(int rows, int items, int h, int outputs, const float* codes, const float* scene, const float* w1,
          const float* b1, const float* w2, const float* b2, float* shared, float* hidden, float* scores) {
  Linear(rows, h, h, scene, h, w1 + h, 2 * h, b1, shared, h);
  // Each row's scene share first, and the items' product added to it (as Linear does).
  for (int b = 0; b < rows; ++b) {
    for (int i = 0; i < items; ++i) std::copy_n(shared + static_cast<size_t>(b) * h, h, hidden + (static_cast<size_t>(b) * items + i) * h);
  }
  Product(rows * items, h, h, codes, h, w1, 2 * h, hidden, h, 1.0f);
  Relu(static_cast<size_t>(rows) * items * h, hidden);
  Linear(rows * items, outputs, h, hidden, h, w2, h, b2, scores, outputs);
}

// The backward of Head: adds its parameters' gradients, sets d_codes and adds into d_scene.
void HeadBackward(int rows, int items, int h, int outputs, const float* codes, const float* scene, const float* w1,
                  const float* w2, const float* hidden, const float* d_scores, float* d_hidden, float* d_shared,
                  float* d_codes, float* d_scene, float* g_w1, float* g_b1, float* g_w2, float* g_b2) {
  const int m = rows * items;
  WeightGradient(m, outputs, h, d_scores, outputs, hidden, h, g_w2, h);
  BiasGradient(m, outputs, d_scores, g_b2);
  InputGradient(m, outputs, h, d_scores, outputs, w2, h, d_hidden, h, 0.0f);
  ReluBackward(static_cast<size_t>(m) * h, hidden, d_hidden);
  // The items' half.
  WeightGradient(m, h, h, d_hidden, h, codes, h, g_w1, 2 * h);
  InputGradient(m, h, h, d_hidden, h, w1, 2 * h, d_codes, h, 0.0f);
  // The scene's half: each row's items' gradients summed.
  std::fill_n(d_shared, static_cast<size_t>(rows) * h, 0.0f);
  for (int b = 0; b < rows; ++b) BiasGradient(items, h, d_hidden + static_cast<size_t>(b) * items * h, d_shared + static_cast<size_t>(b) * h);
  WeightGradient(rows, h, h, d_shared, h, scene, h, g_w1 + h, 2 * h);
  BiasGradient(rows, h, d_shared, g_b1);
  InputGradient(rows, h, h, d_shared, h, w1 + h, 2 * h, d_scene, h, 1.0f);
}

// The backward of a relu layer y = relu(x w^T + b) whose input needs no gradient.
void ReluLayerBackward(int m, int out, int k, const float* x, const float* y, float* d_y, float* g_w, float* g_b) {
  ReluBackward(static_cast<size_t>(m) * out, y, d_y);
  WeightGradient(m, out, k, d_y, out, x, k, g_w, k);
  BiasGradient(m, out, d_y, g_b);
}

}  // namespace

int GoalLayout::pair_input() const { return 2 * (pair_geometry ? kPairGeometry : 2) + 2 * kNumColors; }
int GoalLayout::candidates(int num_blocks) const {
  return num_blocks * (num_blocks - 1) * kScoresPerPair + num_blocks * kNumRegions + (describe_nothing ? 1 : 0);
}

void GoalScores(const GoalLayout& layout, const GoalWeights& w, const float* starts, const float* states, int rows,
                int row_size, GoalForward* f) {
  const int n = BlockCountOf(row_size), h = layout.hidden, S = kScoresPerPair;
  if (n < 2 || n > kMaxBlocks) throw std::invalid_argument("goal decoder: rows of " + std::to_string(row_size) + " floats hold no 2 to 5 blocks");
  f->rows = rows, f->blocks = n, f->pairs = n * (n - 1), f->candidates = layout.candidates(n);
  const int P = f->pairs;
  // The inputs: blocks and pairs.
  GoalInputs(layout, starts, states, row_size, f);
  // Block codes, and the scene's: tanh of a layer over their max-pool.
  float* block_hidden = Sized(f->block_hidden, static_cast<size_t>(rows) * n * h);
  float* block_codes = Sized(f->block_codes, static_cast<size_t>(rows) * n * h);
  ReluLayer(rows * n, h, kBlockInput, f->block_input.data(), w[kBlock1Weight], w[kBlock1Bias], block_hidden);
  ReluLayer(rows * n, h, h, block_hidden, w[kBlock2Weight], w[kBlock2Bias], block_codes);
  float* pooled = Sized(f->pooled, static_cast<size_t>(rows) * h);
  int32_t* pooled_block = Sized(f->pooled_block, static_cast<size_t>(rows) * h);
  for (int b = 0; b < rows; ++b) {
    const float* codes = block_codes + static_cast<size_t>(b) * n * h;
    for (int k = 0; k < h; ++k) {
      int best = 0;
      for (int i = 1; i < n; ++i) best = codes[i * h + k] > codes[best * h + k] ? i : best;
      pooled[b * h + k] = codes[best * h + k];
      pooled_block[b * h + k] = best;
    }
  }
  float* scene = Sized(f->scene, static_cast<size_t>(rows) * h);
  Linear(rows, h, h, pooled, h, w[kEncoder2Weight], h, w[kEncoder2Bias], scene, h);
  for (size_t i = 0; i < static_cast<size_t>(rows) * h; ++i) scene[i] = std::tanh(scene[i]);
  // Pair codes.
  float* pair_hidden = Sized(f->pair_hidden, static_cast<size_t>(rows) * P * h);
  float* pair_codes = Sized(f->pair_codes, static_cast<size_t>(rows) * P * h);
  ReluLayer(rows * P, h, layout.pair_input(), f->pair_input.data(), w[kPair1Weight], w[kPair1Bias], pair_hidden);
  ReluLayer(rows * P, h, h, pair_hidden, w[kPair2Weight], w[kPair2Bias], pair_codes);
  // The heads: relations per pair, regions per block, and "nothing" from the scene alone.
  float* relation_scores = Sized(f->relation_scores, static_cast<size_t>(rows) * P * S);
  float* region_scores = Sized(f->region_scores, static_cast<size_t>(rows) * n * kNumRegions);
  Head(rows, P, h, S, pair_codes, scene, w[kRelationHead1Weight], w[kRelationHead1Bias], w[kRelationHead2Weight],
       w[kRelationHead2Bias], Sized(f->relation_shared, static_cast<size_t>(rows) * h),
       Sized(f->relation_hidden, static_cast<size_t>(rows) * P * h), relation_scores);
  Head(rows, n, h, kNumRegions, block_codes, scene, w[kRegionHead1Weight], w[kRegionHead1Bias],
       w[kRegionHead2Weight], w[kRegionHead2Bias], Sized(f->region_shared, static_cast<size_t>(rows) * h),
       Sized(f->region_hidden, static_cast<size_t>(rows) * n * h), region_scores);
  // The scores side by side per row.
  const int C = f->candidates;
  float* logits = Sized(f->logits, static_cast<size_t>(rows) * C);
  for (int b = 0; b < rows; ++b) {
    float* out = logits + static_cast<size_t>(b) * C;
    std::copy_n(relation_scores + static_cast<size_t>(b) * P * S, P * S, out);
    std::copy_n(region_scores + static_cast<size_t>(b) * n * kNumRegions, n * kNumRegions, out + P * S);
  }
  if (layout.describe_nothing) {  // the last column
    Product(rows, 1, h, scene, h, w[kNothingWeight], h, logits + (C - 1), C, 0.0f);
    for (int b = 0; b < rows; ++b) logits[static_cast<size_t>(b) * C + (C - 1)] += w[kNothingBias][0];
  }
}

double GoalLossGradient(const GoalForward& f, const uint8_t* targets, float scale, std::vector<float>* d_logits) {
  const int C = f.candidates;
  d_logits->assign(static_cast<size_t>(f.rows) * C, 0.0f);
  double loss = 0;
  for (int b = 0; b < f.rows; ++b) {
    const float* logits = f.logits.data() + static_cast<size_t>(b) * C;
    const uint8_t* target = targets + static_cast<size_t>(b) * C;
    if (std::none_of(target, target + C, [](uint8_t t) { return t != 0; })) continue;
    // Both log-sum-exps from their maxima.
    float all_max = -std::numeric_limits<float>::infinity(), said_max = all_max;
    for (int c = 0; c < C; ++c) {
      all_max = std::max(all_max, logits[c]);
      if (target[c]) said_max = std::max(said_max, logits[c]);
    }
    float all_sum = 0, said_sum = 0;
    for (int c = 0; c < C; ++c) {
      const float e = std::exp(logits[c] - all_max);
      all_sum += e;
      if (target[c]) said_sum += std::exp(logits[c] - said_max);
    }
    const float all = all_max + std::log(all_sum), said = said_max + std::log(said_sum);
    loss += all - said;
    // d/dlogit: its softmax over all, less its softmax over the targets.
    float* d = d_logits->data() + static_cast<size_t>(b) * C;
    for (int c = 0; c < C; ++c) {
      d[c] = scale * (std::exp(logits[c] - all) - (target[c] ? std::exp(logits[c] - said) : 0.0f));
    }
  }
  return loss;
}

void GoalBackward(const GoalLayout& layout, const GoalWeights& w, const GoalForward& f, const float* d_logits,
                  GoalScratch* s, const GoalGradients& g) {
  const int rows = f.rows, n = f.blocks, P = f.pairs, C = f.candidates, h = layout.hidden;
  const int S = kScoresPerPair;
  // The scores' gradients, per head.
  float* d_relation_scores = Sized(s->d_relation_scores, static_cast<size_t>(rows) * P * S);
  float* d_region_scores = Sized(s->d_region_scores, static_cast<size_t>(rows) * n * kNumRegions);
  for (int b = 0; b < rows; ++b) {
    const float* d = d_logits + static_cast<size_t>(b) * C;
    std::copy_n(d, P * S, d_relation_scores + static_cast<size_t>(b) * P * S);
    std::copy_n(d + P * S, n * kNumRegions, d_region_scores + static_cast<size_t>(b) * n * kNumRegions);
  }
  // The heads, into the pair and block codes and the scene.
  float* d_scene = Zeroed(s->d_scene, static_cast<size_t>(rows) * h);
  float* d_pair_codes = Sized(s->d_pair_codes, static_cast<size_t>(rows) * P * h);
  float* d_block_codes = Sized(s->d_block_codes, static_cast<size_t>(rows) * n * h);
  float* d_shared = Sized(s->d_relation_shared, static_cast<size_t>(rows) * h);
  HeadBackward(rows, P, h, S, f.pair_codes.data(), f.scene.data(), w[kRelationHead1Weight], w[kRelationHead2Weight],
               f.relation_hidden.data(), d_relation_scores, Sized(s->d_relation_hidden, static_cast<size_t>(rows) * P * h),
               d_shared, d_pair_codes, d_scene, g[kRelationHead1Weight], g[kRelationHead1Bias],
               g[kRelationHead2Weight], g[kRelationHead2Bias]);
  HeadBackward(rows, n, h, kNumRegions, f.block_codes.data(), f.scene.data(), w[kRegionHead1Weight],
               w[kRegionHead2Weight], f.region_hidden.data(), d_region_scores,
               Sized(s->d_region_hidden, static_cast<size_t>(rows) * n * h), d_shared, d_block_codes, d_scene,
               g[kRegionHead1Weight], g[kRegionHead1Bias], g[kRegionHead2Weight], g[kRegionHead2Bias]);
  if (layout.describe_nothing) {
    float* d_nothing = Sized(s->d_nothing, rows);
    for (int b = 0; b < rows; ++b) d_nothing[b] = d_logits[static_cast<size_t>(b) * C + (C - 1)];
    WeightGradient(rows, 1, h, d_nothing, 1, f.scene.data(), h, g[kNothingWeight], h);
    BiasGradient(rows, 1, d_nothing, g[kNothingBias]);
    InputGradient(rows, 1, h, d_nothing, 1, w[kNothingWeight], h, d_scene, h, 1.0f);
  }
  // The scene's tanh and layer, and its max-pool back into the block codes.
  for (size_t i = 0; i < static_cast<size_t>(rows) * h; ++i) d_scene[i] *= 1.0f - f.scene[i] * f.scene[i];
  WeightGradient(rows, h, h, d_scene, h, f.pooled.data(), h, g[kEncoder2Weight], h);
  BiasGradient(rows, h, d_scene, g[kEncoder2Bias]);
  float* d_pooled = Sized(s->d_pooled, static_cast<size_t>(rows) * h);
  InputGradient(rows, h, h, d_scene, h, w[kEncoder2Weight], h, d_pooled, h, 0.0f);
  for (int b = 0; b < rows; ++b) {
    for (int k = 0; k < h; ++k) {
      d_block_codes[(static_cast<size_t>(b) * n + f.pooled_block[b * h + k]) * h + k] += d_pooled[b * h + k];
    }
  }
  // The pair layers.
  ReluLayerBackward(rows * P, h, h, f.pair_hidden.data(), f.pair_codes.data(), d_pair_codes, g[kPair2Weight],
                    g[kPair2Bias]);
  float* d_pair_hidden = Sized(s->d_pair_hidden, static_cast<size_t>(rows) * P * h);
  InputGradient(rows * P, h, h, d_pair_codes, h, w[kPair2Weight], h, d_pair_hidden, h, 0.0f);
  ReluLayerBackward(rows * P, h, layout.pair_input(), f.pair_input.data(), f.pair_hidden.data(), d_pair_hidden,
                    g[kPair1Weight], g[kPair1Bias]);
  // The block layers.
  ReluLayerBackward(rows * n, h, h, f.block_hidden.data(), f.block_codes.data(), d_block_codes, g[kBlock2Weight],
                    g[kBlock2Bias]);
  float* d_block_hidden = Sized(s->d_block_hidden, static_cast<size_t>(rows) * n * h);
  InputGradient(rows * n, h, h, d_block_codes, h, w[kBlock2Weight], h, d_block_hidden, h, 0.0f);
  ReluLayerBackward(rows * n, h, kBlockInput, f.block_input.data(), f.block_hidden.data(), d_block_hidden,
                    g[kBlock1Weight], g[kBlock1Bias]);
}

}  // namespace higher
