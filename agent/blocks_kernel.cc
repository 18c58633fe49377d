#include "agent/blocks_kernel.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "agent/kernel_parts.h"
#include "envs/goal.h"

namespace higher {

namespace {

// Per-slot inputs: position and colour (kFloatsPerBlock), and the pusher relative to the block.
constexpr int kOwnFeatures = kFloatsPerBlock + 2;
// What a masked score is set to before the softmax (QNetworkImpl's masked_fill value).
constexpr float kMaskedScore = -1e9f;
// Widest attention the backward's per-slot buffer holds (the network's is 32).
constexpr int kMaxAttention = 256;
// A row's token scores: the query bias's, then each colour weight's (BlocksCode::token_scores).
constexpr int kScoreRows = 1 + kNumColors;

// Eight floats as one vector (GCC's vector extension): sums kept in registers, in an order that
// is the same whichever instruction set a copy of the kernel is compiled for.
constexpr int kLanes = 8;
using Lanes = float __attribute__((vector_size(kLanes * sizeof(float))));

// FiLM: out = relu(z (1 + gamma) + beta), with each row's (gamma, beta) [rows, 2h] shared by
// its `slots` vectors of z [rows, slots, h].
void Film(int rows, int slots, int h, const float* __restrict film, const float* __restrict z, float* __restrict out) {
  for (int b = 0; b < rows; ++b) {
    const float* gamma = film + static_cast<size_t>(b) * 2 * h;
    const float* beta = gamma + h;
    for (int i = 0; i < slots; ++i) {
      const size_t at = (static_cast<size_t>(b) * slots + i) * h;
      for (int k = 0; k < h; ++k) out[at + k] = std::max(0.0f, z[at + k] * (1.0f + gamma[k]) + beta[k]);
    }
  }
}
// FiLM's backward: d_z, and d_film [rows, 2h] (set, not added). `active` is positive where the
// relu passed (its output, or its input).
void FilmBackward(int rows, int slots, int h, const float* __restrict film, const float* __restrict z,
                  const float* __restrict active, const float* __restrict d_out, float* __restrict d_z,
                  float* __restrict d_film) {
  for (int b = 0; b < rows; ++b) {
    const float* gamma = film + static_cast<size_t>(b) * 2 * h;
    float* d_gamma = d_film + static_cast<size_t>(b) * 2 * h;
    float* d_beta = d_gamma + h;
    std::fill_n(d_gamma, 2 * h, 0.0f);
    for (int i = 0; i < slots; ++i) {
      const size_t at = (static_cast<size_t>(b) * slots + i) * h;
      for (int k = 0; k < h; ++k) {
        const float passed = d_out[at + k];  // loaded unconditionally, so that the loop vectorizes
        const float d = active[at + k] > 0.0f ? passed : 0.0f;
        d_z[at + k] = d * (1.0f + gamma[k]);
        d_gamma[k] += d * z[at + k];
        d_beta[k] += d;
      }
    }
  }
}

// The batch's longest instruction: positions after it are padding in every row.
void ReadTokens(const BlocksLayout& layout, const BlocksInput& input, BlocksCode* code) {
  const int rows = input.rows, v = layout.vocab_size;
  int length = 1;
  for (int b = 0; b < rows; ++b) length = std::max(length, static_cast<int>(input.lengths[b]));
  length = std::min(length, layout.token_length);
  code->rows = rows;
  code->length = length;
  int32_t* tokens = Sized(code->tokens, static_cast<size_t>(rows) * length);
  int32_t* code_tokens = Sized(code->code_tokens, static_cast<size_t>(rows) * length);
  for (int b = 0; b < rows; ++b) {
    for (int l = 0; l < length; ++l) {
      const int32_t id = input.tokens[static_cast<size_t>(b) * input.token_stride + l];
      if (id < 0 || id >= v) {
        throw std::out_of_range("instruction token id " + std::to_string(id) + " in row " + std::to_string(b) +
                                " is outside the vocabulary (0.." + std::to_string(v - 1) + ")");
      }
      tokens[b * length + l] = id;
      code_tokens[b * length + l] = layout.code_tokens[id];
    }
  }
}

// The rows of the place table a token reads: its position, or (bag) the code's ids (colour words
// as <unk>) one and two tokens before it (0 before the start) in the table's halves [0, V) and [V, 2V).
std::array<int32_t, 2> PlaceRows(const BlocksLayout& layout, const BlocksCode& code, int b, int l) {
  if (!layout.bag) return {l, -1};
  const int32_t* row = code.code_tokens.data() + static_cast<size_t>(b) * code.length;
  return {l >= 1 ? row[l - 1] : 0, layout.vocab_size + (l >= 2 ? row[l - 2] : 0)};
}

// The sizes and parameters every layer of one pass reads: the weights (layout.offset applies)
// and, in a backward, the gradients it adds to.
struct Pass {
  const BlocksLayout& layout;
  const float* weights;
  float* grads;
  int rows, n, d, h, g, e, v, length, dirs, actions, own_w, sender_w, in1, slots, tokens;

  Pass(const BlocksLayout& l, const float* weights_in, float* grads_in, int rows_in, int length_in)
      : layout(l), weights(weights_in), grads(grads_in), rows(rows_in), n(l.num_blocks), d(l.attention), h(l.hidden),
        g(l.code), e(l.embedding), v(l.vocab_size), length(length_in), dirs(l.directions), actions(n * dirs),
        own_w(kOwnFeatures + d), sender_w(kFloatsPerBlock + d), in1(own_w + h), slots(rows * n), tokens(rows * length) {
    // Slot attention keeps a slot's read and its gradient in buffers of this width.
    if (d > kMaxAttention) throw std::logic_error("blocks kernel: attention width above " + std::to_string(kMaxAttention));
  }
  const float* w(BlocksTensor t) const { return weights + layout.offset[t]; }
  float* dw(BlocksTensor t) const { return grads + layout.offset[t]; }
};

// --- The instruction's code ---

// The code: every position's embedding (colour words as <unk> with colour_free_code), or with
// bag their sum, through one layer and a relu.
void InstructionCode(const Pass& p, BlocksCode* code) {
  const int rows = p.rows, e = p.e, g = p.g, length = p.length;
  const int32_t* code_tokens = code->code_tokens.data();
  const float* embedding = p.w(kEmbedding);
  const int flat_w = p.layout.flat_width(length), flat_ld = p.layout.flat_stride();
  float* flat = p.layout.bag ? Zeroed(code->flat_input, static_cast<size_t>(rows) * e)
                             : Sized(code->flat_input, static_cast<size_t>(rows) * length * e);
  for (int t = 0; t < rows * length; ++t) {
    const float* from = embedding + static_cast<size_t>(code_tokens[t]) * e;
    if (!p.layout.bag) {
      std::copy_n(from, e, flat + t * e);
      continue;
    }
    float* to = flat + static_cast<size_t>(t / length) * e;
    for (int k = 0; k < e; ++k) to[k] += from[k];
  }
  float* codes = Sized(code->code, static_cast<size_t>(rows) * g);
  Linear(rows, g, flat_w, flat, flat_w, p.w(kFlatWeight), flat_ld, p.w(kFlatBias), codes, g);
  for (int i = 0; i < rows * g; ++i) codes[i] = std::max(0.0f, codes[i]);
}
// Its backward, from s.d_code; the padding id's embedding gets no gradient (torch's padding_idx).
void InstructionCodeBackward(const Pass& p, const BlocksCode& code, BlocksScratch* s) {
  const int rows = p.rows, g = p.g, e = p.e, length = p.length, tokens = p.tokens;
  const float* d_code = s->d_code.data();
  float* d_code_pre = Sized(s->d_code_pre, static_cast<size_t>(rows) * g);
  for (int i = 0; i < rows * g; ++i) d_code_pre[i] = code.code[i] > 0.0f ? d_code[i] : 0.0f;
  const int flat_w = p.layout.flat_width(length), flat_ld = p.layout.flat_stride();
  WeightGradient(rows, g, flat_w, d_code_pre, g, code.flat_input.data(), flat_w, p.dw(kFlatWeight), flat_ld);
  BiasGradient(rows, g, d_code_pre, p.dw(kFlatBias));
  float* d_flat = Sized(s->d_flat_input, static_cast<size_t>(rows) * flat_w);
  InputGradient(rows, g, flat_w, d_code_pre, g, p.w(kFlatWeight), flat_ld, d_flat, flat_w, 0.0f);
  float* d_embedding = p.dw(kEmbedding);
  for (int t = 0; t < tokens; ++t) {
    const int32_t id = code.code_tokens[t];
    if (id == 0) continue;
    // flat: each position's own slice; bag: the row's one sum, which every token fed.
    const float* from = d_flat + static_cast<size_t>(p.layout.bag ? t / length : t) * e;
    for (int k = 0; k < e; ++k) d_embedding[static_cast<size_t>(id) * e + k] += from[k];
  }
}

// One projection of the tokens (keys or values): the vocabulary's part and the place's (the
// positions', or with bag the two tokens before), summed per token; the bias once.
void ProjectTokens(const Pass& p, BlocksTensor weight, BlocksTensor bias, const BlocksCode& code, std::vector<float>& table,
                   std::vector<float>& place, std::vector<float>& out) {
  const int rows = p.rows, length = p.length, e = p.e, d = p.d, v = p.v;
  const int place_rows = p.layout.place_rows(length);
  float* table_data = Sized(table, static_cast<size_t>(v) * d);
  float* place_data = Sized(place, static_cast<size_t>(place_rows) * d);
  Product(v, d, e, p.w(kEmbedding), e, p.w(weight), e, table_data, d, 0.0f);
  Product(place_rows, d, e, p.w(kTokenPositions), e, p.w(weight), e, place_data, d, 0.0f);
  AddBias(p.layout.bias_rows(length), d, p.w(bias), p.layout.bag ? table_data : place_data);
  float* out_data = Sized(out, static_cast<size_t>(rows) * length * d);
  for (int b = 0; b < rows; ++b) {
    for (int l = 0; l < length; ++l) {
      const float* from_table = table_data + static_cast<size_t>(code.tokens[b * length + l]) * d;
      const std::array<int32_t, 2> places = PlaceRows(p.layout, code, b, l);
      const float* from_place = place_data + static_cast<size_t>(places[0]) * d;
      float* to = out_data + (static_cast<size_t>(b) * length + l) * d;
      for (int k = 0; k < d; ++k) to[k] = from_table[k] + from_place[k];
      if (places[1] < 0) continue;
      const float* from_second = place_data + static_cast<size_t>(places[1]) * d;
      for (int k = 0; k < d; ++k) to[k] += from_second[k];
    }
  }
}
// Its backward, from d_out: to the vocabulary and place tables, and those to the embedding, the
// positions (or the context table) and the projection.
void ProjectTokensBackward(const Pass& p, const BlocksCode& code, const float* d_out, BlocksTensor weight, BlocksTensor bias,
                           std::vector<float>& table, std::vector<float>& place) {
  const int v = p.v, d = p.d, e = p.e, length = p.length, tokens = p.tokens;
  const float* embedding = p.w(kEmbedding);
  const int place_rows = p.layout.place_rows(length);
  float* d_table = Zeroed(table, static_cast<size_t>(v) * d);
  float* d_place = Zeroed(place, static_cast<size_t>(place_rows) * d);
  for (int t = 0; t < tokens; ++t) {
    const float* from = d_out + static_cast<size_t>(t) * d;
    float* to_table = d_table + static_cast<size_t>(code.tokens[t]) * d;
    for (int k = 0; k < d; ++k) to_table[k] += from[k];
    for (int32_t place_row : PlaceRows(p.layout, code, t / length, t % length)) {
      if (place_row < 0) continue;
      float* to_place = d_place + static_cast<size_t>(place_row) * d;
      for (int k = 0; k < d; ++k) to_place[k] += from[k];
    }
  }
  WeightGradient(v, d, e, d_table, d, embedding, e, p.dw(weight), e);
  WeightGradient(place_rows, d, e, d_place, d, p.w(kTokenPositions), e, p.dw(weight), e);
  BiasGradient(p.layout.bias_rows(length), d, p.layout.bag ? d_table : d_place, p.dw(bias));
  InputGradient(v, d, e, d_table, d, p.w(weight), e, p.dw(kEmbedding), e, 1.0f);
  InputGradient(place_rows, d, e, d_place, d, p.w(weight), e, p.dw(kTokenPositions), e, 1.0f);
}

// The query's weights per width column: its bias, then one weight per colour, then zeros (a
// vector's lanes; BlocksCode::token_scores's rows).
static_assert(kScoreRows <= kLanes, "a width column's query weights fill one vector");
void QueryLanes(const Pass& p, Lanes* lanes) {
  const float* weight = p.w(kQueryWeight);
  const float* bias = p.w(kQueryBias);
  for (int k = 0; k < p.d; ++k) {
    Lanes column = {};
    column[0] = bias[k];
    for (int c = 0; c < kNumColors; ++c) column[1 + c] = weight[k * kNumColors + c];
    lanes[k] = column;
  }
}

// The scores of tokens `first` to `first + kCount` (each row's bias, then colours), summed over the
// width in order; several tokens at a time, so that their sums stay in registers.
template <int kCount>
void ScoreTokens(const Pass& p, int first, const float* __restrict keys, const Lanes* __restrict lanes,
                 float* __restrict token_scores) {
  const int d = p.d, length = p.length;
  Lanes sums[kCount] = {};
  for (int k = 0; k < d; ++k) {
    for (int j = 0; j < kCount; ++j) sums[j] += keys[static_cast<size_t>(first + j) * d + k] * lanes[k];
  }
  for (int j = 0; j < kCount; ++j) {
    const int b = (first + j) / length, l = (first + j) % length;
    float* row = token_scores + static_cast<size_t>(b) * kScoreRows * length;
    for (int r = 0; r < kScoreRows; ++r) row[r * length + l] = sums[j][r];
  }
}

// What the scores need from the keys: their products with the query's bias and colour weights
// (the query is linear in a slot's colour), laid out per row as [1 + colours, length], so that a
// slot's scores of the tokens are sums along contiguous rows.
void QueryScores(const Pass& p, BlocksCode* code) {
  constexpr int kTokensAtOnce = 4;
  Lanes lanes[kMaxAttention];
  QueryLanes(p, lanes);
  float* token_scores = Sized(code->token_scores, static_cast<size_t>(p.rows) * kScoreRows * p.length);
  const float* keys = code->keys.data();
  int first = 0;
  for (; first + kTokensAtOnce <= p.tokens; first += kTokensAtOnce) ScoreTokens<kTokensAtOnce>(p, first, keys, lanes, token_scores);
  for (; first < p.tokens; ++first) ScoreTokens<1>(p, first, keys, lanes, token_scores);
}

// The query's gradient for width columns `from` on, kWidth at a time (its sums over the tokens in
// registers): d_bias[k] += sum_t d_bias_scores[t] keys[t, k], and likewise each colour's weight.
template <int kWidth>
int QueryGradientColumns(const Pass& p, int from, const float* __restrict keys, const float* __restrict d_colour_scores,
                         const float* __restrict d_bias_scores) {
  const int d = p.d;
  float* d_weight = p.dw(kQueryWeight);
  float* d_bias = p.dw(kQueryBias);
  for (; from + kWidth <= d; from += kWidth) {
    float sums[kScoreRows][kWidth] = {};
    for (int t = 0; t < p.tokens; ++t) {
      const float* __restrict key = keys + static_cast<size_t>(t) * d + from;
      const float* __restrict d_colours = d_colour_scores + static_cast<size_t>(t) * kNumColors;
      for (int k = 0; k < kWidth; ++k) sums[0][k] += d_bias_scores[t] * key[k];
      for (int c = 0; c < kNumColors; ++c) {
        for (int k = 0; k < kWidth; ++k) sums[1 + c][k] += d_colours[c] * key[k];
      }
    }
    for (int k = 0; k < kWidth; ++k) {
      d_bias[from + k] += sums[0][k];
      for (int c = 0; c < kNumColors; ++c) d_weight[(from + k) * kNumColors + c] += sums[1 + c][k];
    }
  }
  return from;
}

// Its backward, from s.d_colour_scores and s.d_bias_scores: the keys' gradient into s.d_keys, and
// the query's.
void QueryScoresBackward(const Pass& p, const BlocksCode& code, BlocksScratch* s) {
  const int tokens = p.tokens, d = p.d;
  const float* d_colour_scores = s->d_colour_scores.data();
  const float* d_bias_scores = s->d_bias_scores.data();
  // The keys': each token's score gradients times the query's weights, a width column each.
  float by_colour[kNumColors][kMaxAttention];
  const float* weight = p.w(kQueryWeight);
  for (int k = 0; k < d; ++k) {
    for (int c = 0; c < kNumColors; ++c) by_colour[c][k] = weight[k * kNumColors + c];
  }
  const float* __restrict query_bias = p.w(kQueryBias);
  float* d_keys = Sized(s->d_keys, static_cast<size_t>(tokens) * d);
  for (int t = 0; t < tokens; ++t) {
    const float d_bias = d_bias_scores[t];
    const float* __restrict d_colours = d_colour_scores + static_cast<size_t>(t) * kNumColors;
    float* __restrict d_key = d_keys + static_cast<size_t>(t) * d;
    for (int k = 0; k < d; ++k) {
      float sum = d_bias * query_bias[k];
      for (int c = 0; c < kNumColors; ++c) sum += d_colours[c] * by_colour[c][k];
      d_key[k] = sum;
    }
  }
  // The query's: the keys times the score gradients, summed over the tokens.
  const float* keys = code.keys.data();
  const int column = QueryGradientColumns<8>(p, 0, keys, d_colour_scores, d_bias_scores);
  QueryGradientColumns<1>(p, column, keys, d_colour_scores, d_bias_scores);
}

// The code's FiLM parameters and its share of layer1, the same for every slot of a row.
void CodeFilm(const Pass& p, BlocksCode* code) {
  const int rows = p.rows, g = p.g, h = p.h, own_h = p.in1;
  const float* codes = code->code.data();
  auto linear = [&](BlocksTensor weight, BlocksTensor bias, std::vector<float>& out) {
    float* out_data = Sized(out, static_cast<size_t>(rows) * 2 * h);
    Linear(rows, 2 * h, g, codes, g, p.w(weight), g, p.w(bias), out_data, 2 * h);
  };
  linear(kFilmPairWeight, kFilmPairBias, code->film_pair);
  linear(kFilm1Weight, kFilm1Bias, code->film1);
  linear(kFilm2Weight, kFilm2Bias, code->film2);
  Product(rows, h, g, codes, g, p.w(kLayer1Weight) + (own_h), own_h + g, Sized(code->layer1_code, static_cast<size_t>(rows) * h),
          h, 0.0f);
}
// Its backward, from the three FiLMs' gradients, adding to s.d_code (layer1's share of it is
// Layer1Backward's).
void CodeFilmBackward(const Pass& p, const BlocksCode& code, BlocksScratch* s) {
  const int rows = p.rows, g = p.g, h = p.h;
  float* d_code = s->d_code.data();
  auto film_backward = [&](const float* d_film, BlocksTensor weight, BlocksTensor bias) {
    WeightGradient(rows, 2 * h, g, d_film, 2 * h, code.code.data(), g, p.dw(weight), g);
    BiasGradient(rows, 2 * h, d_film, p.dw(bias));
    InputGradient(rows, 2 * h, g, d_film, 2 * h, p.w(weight), g, d_code, g, 1.0f);
  };
  film_backward(s->d_film_pair.data(), kFilmPairWeight, kFilmPairBias);
  film_backward(s->d_film1.data(), kFilm1Weight, kFilm1Bias);
  film_backward(s->d_film2.data(), kFilm2Weight, kFilm2Bias);
}

// --- The blocks ---

// Each slot's own features (position, colour, pusher relative to it) and what it sends.
void SlotFeatures(const Pass& p, const BlocksInput& input, BlocksHead* head) {
  const int rows = p.rows, n = p.n, own_w = p.own_w, sender_w = p.sender_w, obs = p.layout.observation_size();
  const size_t slots = static_cast<size_t>(rows) * n;
  const float* scale = p.layout.observation_scale.data();
  float* colours = Sized(head->colours, slots * kNumColors);
  float* own = Sized(head->own, slots * own_w);
  float* sender = Sized(head->sender, slots * sender_w);
  for (int b = 0; b < rows; ++b) {
    const float* x = input.observations + static_cast<size_t>(b) * obs;
    const float pusher_x = x[n * kFloatsPerBlock] * scale[n * kFloatsPerBlock];
    const float pusher_y = x[n * kFloatsPerBlock + 1] * scale[n * kFloatsPerBlock + 1];
    for (int i = 0; i < n; ++i) {
      const size_t slot = static_cast<size_t>(b) * n + i;
      float* o = own + slot * own_w;
      float* s = sender + slot * sender_w;
      for (int k = 0; k < kFloatsPerBlock; ++k) o[k] = s[k] = x[i * kFloatsPerBlock + k] * scale[i * kFloatsPerBlock + k];
      o[kFloatsPerBlock] = pusher_x - o[0];
      o[kFloatsPerBlock + 1] = pusher_y - o[1];
      std::copy_n(o + 2, kNumColors, colours + slot * kNumColors);
    }
  }
}

// out[k] = the sum over tokens l of weight[l] values[l, k], skipping weights of 0, each sum in
// token order; `kWidth` columns at a time, so that the sums stay in registers.
template <int kWidth>
int AddWeightedColumns(int from, int d, int length, const float* __restrict weight, const float* __restrict values,
                       float* __restrict out) {
  for (; from + kWidth <= d; from += kWidth) {
    float sum[kWidth] = {};
    for (int l = 0; l < length; ++l) {
      if (weight[l] == 0.0f) continue;
      const float* __restrict value = values + static_cast<size_t>(l) * d + from;
      for (int k = 0; k < kWidth; ++k) sum[k] += weight[l] * value[k];
    }
    std::copy_n(sum, kWidth, out + from);
  }
  return from;
}

// Slot attention: each slot's colour scores the tokens, and the softmax-weighted values are what
// it reads (into its own features and what it sends).
void SlotAttention(const Pass& p, const BlocksCode& code, BlocksHead* head) {
  const int rows = p.rows, n = p.n, d = p.d, length = p.length, own_w = p.own_w, sender_w = p.sender_w;
  const size_t slots = static_cast<size_t>(rows) * n;
  const float* colours = head->colours.data();
  float* own = head->own.data();
  float* sender = head->sender.data();
  float* attention = Sized(head->attention, slots * length);
  const float inverse_sqrt_width = 1.0f / std::sqrt(static_cast<float>(d));
  for (int b = 0; b < rows; ++b) {
    const float* __restrict scores = code.token_scores.data() + static_cast<size_t>(b) * kScoreRows * length;
    const int32_t* __restrict tokens = code.tokens.data() + static_cast<size_t>(b) * length;
    const float* values = code.values.data() + static_cast<size_t>(b) * length * d;
    for (int i = 0; i < n; ++i) {
      const size_t slot = static_cast<size_t>(b) * n + i;
      const float* __restrict colour = colours + slot * kNumColors;
      float* __restrict a = attention + slot * length;
      for (int l = 0; l < length; ++l) {
        float score = scores[l];
        for (int c = 0; c < kNumColors; ++c) score += colour[c] * scores[(c + 1) * length + l];
        a[l] = tokens[l] == 0 ? kMaskedScore : score * inverse_sqrt_width;
      }
      float top = kMaskedScore;
      for (int l = 0; l < length; ++l) top = std::max(top, a[l]);
      // A masked token's weight is exactly 0 (its exp underflows) unless every token is masked.
      const bool any_unmasked = top > kMaskedScore;
      float sum = 0.0f;
      for (int l = 0; l < length; ++l) {
        a[l] = any_unmasked && a[l] == kMaskedScore ? 0.0f : std::exp(a[l] - top);
        sum += a[l];
      }
      for (int l = 0; l < length; ++l) a[l] /= sum;
      // Tokens of weight 0 add nothing to the read, so they are skipped.
      float context[kMaxAttention];
      int column = AddWeightedColumns<32>(0, d, length, a, values, context);
      column = AddWeightedColumns<8>(column, d, length, a, values, context);
      AddWeightedColumns<1>(column, d, length, a, values, context);
      std::copy_n(context, d, own + slot * own_w + kOwnFeatures);
      std::copy_n(context, d, sender + slot * sender_w + kFloatsPerBlock);
    }
  }
}
// Its backward, from the reads' gradients in s.d_own and s.d_sender_input: the read's gradient
// reaches the values (s.d_values) and, through the softmax, the scores (s.d_colour_scores and
// s.d_bias_scores).
void SlotAttentionBackward(const Pass& p, const BlocksCode& code, const BlocksHead& head, BlocksScratch* s) {
  const int rows = p.rows, n = p.n, d = p.d, length = p.length, tokens = p.tokens, own_w = p.own_w, sender_w = p.sender_w;
  const float* d_own = s->d_own.data();
  const float* d_sender_input = s->d_sender_input.data();
  float* d_values = Zeroed(s->d_values, static_cast<size_t>(tokens) * d);
  float* d_colour_scores = Zeroed(s->d_colour_scores, static_cast<size_t>(tokens) * kNumColors);
  float* d_bias_scores = Zeroed(s->d_bias_scores, static_cast<size_t>(tokens));
  float* d_scores = Sized(s->d_scores, static_cast<size_t>(length));
  const float inverse_sqrt_width = 1.0f / std::sqrt(static_cast<float>(d));
  for (int b = 0; b < rows; ++b) {
    for (int i = 0; i < n; ++i) {
      const size_t slot = static_cast<size_t>(b) * n + i;
      const float* a = head.attention.data() + slot * length;
      const float* own_context = d_own + slot * own_w + kOwnFeatures;
      const float* sent_context = d_sender_input + slot * sender_w + kFloatsPerBlock;
      float d_context[kMaxAttention];
      for (int k = 0; k < d; ++k) d_context[k] = own_context[k] + sent_context[k];
      // Tokens of weight 0 (masked ones among them) pass no gradient to their value or score.
      float weighted = 0.0f;
      for (int l = 0; l < length; ++l) {
        if (a[l] == 0.0f) continue;
        const size_t t = static_cast<size_t>(b) * length + l;
        const float* value = code.values.data() + t * d;
        float* d_value = d_values + t * d;
        float dot = 0.0f;
        for (int k = 0; k < d; ++k) dot += d_context[k] * value[k];
        for (int k = 0; k < d; ++k) d_value[k] += a[l] * d_context[k];  // apart, so that it vectorizes
        d_scores[l] = dot;
        weighted += a[l] * dot;
      }
      const float* colour = head.colours.data() + slot * kNumColors;
      for (int l = 0; l < length; ++l) {
        const size_t t = static_cast<size_t>(b) * length + l;
        if (code.tokens[t] == 0 || a[l] == 0.0f) continue;  // masked: the score was replaced
        const float d_score = a[l] * (d_scores[l] - weighted) * inverse_sqrt_width;
        for (int c = 0; c < kNumColors; ++c) d_colour_scores[t * kNumColors + c] += d_score * colour[c];
        d_bias_scores[t] += d_score;
      }
    }
  }
}

// The reads (attention and what it read, in own and sender) of a forward of the same code whose
// slots had the same colours; false, and nothing taken, if any colour differs.
bool TakeReads(const Pass& p, const BlocksHead& from, BlocksHead* head) {
  const int d = p.d, own_w = p.own_w, sender_w = p.sender_w;
  const size_t slots = static_cast<size_t>(p.slots);
  if (from.attention.size() < slots * p.length ||
      !std::equal(head->colours.begin(), head->colours.begin() + slots * kNumColors, from.colours.begin())) {
    return false;
  }
  std::copy_n(from.attention.begin(), slots * p.length, Sized(head->attention, slots * p.length));
  for (size_t slot = 0; slot < slots; ++slot) {
    std::copy_n(from.own.data() + slot * own_w + kOwnFeatures, d, head->own.data() + slot * own_w + kOwnFeatures);
    std::copy_n(from.sender.data() + slot * sender_w + kFloatsPerBlock, d,
                head->sender.data() + slot * sender_w + kFloatsPerBlock);
  }
  return true;
}

// One pair's FiLM before the relu, (receiver + sender) (1 + gamma) + beta. The forward and the
// backward both compute it, so that the pairs [rows, n, n, h] are never stored.
inline float PairFilm(float to, float from, float gamma, float beta) { return (to + from) * (1.0f + gamma) + beta; }

// One pair's backward, from its slot's message gradient times `keep`: adds the gradient through
// its FiLM's relu to gamma, beta, the receiver and the sender.
void PairBackward(int h, const float* __restrict to, const float* __restrict from, const float* __restrict gamma,
                  const float* __restrict beta, const float* __restrict d_message, float keep, float* __restrict d_gamma,
                  float* __restrict d_beta, float* __restrict d_to, float* __restrict d_from) {
  for (int k = 0; k < h; ++k) {
    const float passed = d_message[k] * keep;
    const float d = PairFilm(to[k], from[k], gamma[k], beta[k]) > 0.0f ? passed : 0.0f;
    const float d_in = d * (1.0f + gamma[k]);
    d_gamma[k] += d * (to[k] + from[k]);
    d_beta[k] += d;
    d_to[k] += d_in;
    d_from[k] += d_in;
  }
}

// Messages: receiver i and sender j through one layer (its two parts computed per slot), FiLM,
// and the mean over j != i; layer1's input is each slot's own features and its message.
void Messages(const Pass& p, const BlocksCode& code, BlocksHead* head) {
  const int rows = p.rows, n = p.n, h = p.h, own_w = p.own_w, sender_w = p.sender_w, in1 = p.in1;
  const size_t slots = static_cast<size_t>(rows) * n;
  const float* own = head->own.data();
  const float* sender = head->sender.data();
  float* receiver = Sized(head->receiver, slots * h);
  float* sent = Sized(head->sent, slots * h);
  Linear(static_cast<int>(slots), h, own_w, own, own_w, p.w(kReceiverWeight), own_w, p.w(kReceiverBias), receiver, h);
  Product(static_cast<int>(slots), h, sender_w, sender, sender_w, p.w(kSenderWeight), sender_w, sent, h, 0.0f);
  float* layer1_input = Sized(head->layer1_input, slots * in1);
  const float share = 1.0f / static_cast<float>(std::max(n - 1, 1));
  for (int b = 0; b < rows; ++b) {
    const float* __restrict gamma = code.film_pair.data() + static_cast<size_t>(b) * 2 * h;
    const float* __restrict beta = gamma + h;
    for (int i = 0; i < n; ++i) {
      const size_t slot = static_cast<size_t>(b) * n + i;
      float* __restrict message = layer1_input + slot * in1 + own_w;
      std::copy_n(own + slot * own_w, own_w, layer1_input + slot * in1);
      std::fill_n(message, h, 0.0f);
      const float* __restrict to = receiver + slot * h;
      for (int j = 0; j < n; ++j) {
        if (j == i) continue;
        const float* __restrict from = sent + (static_cast<size_t>(b) * n + j) * h;
        for (int k = 0; k < h; ++k) message[k] += std::max(0.0f, PairFilm(to[k], from[k], gamma[k], beta[k]));
      }
      for (int k = 0; k < h; ++k) message[k] *= share;
    }
  }
}
// Its backward, from layer1's input gradient (s.d_layer1_input): the pair FiLM's (s.d_film_pair),
// and each slot's own features' (s.d_own, also through layer1) and sent read's (s.d_sender_input).
// One pass over the pairs, recomputing each; the sums run in the order of a pass over stored pairs.
void MessagesBackward(const Pass& p, const BlocksCode& code, const BlocksHead& head, BlocksScratch* s) {
  const int rows = p.rows, n = p.n, h = p.h, own_w = p.own_w, sender_w = p.sender_w, in1 = p.in1, slots = p.slots;
  const float* d_layer1_input = s->d_layer1_input.data();
  const float* receiver = head.receiver.data();
  const float* sent = head.sent.data();
  const float share = 1.0f / static_cast<float>(std::max(n - 1, 1));
  float* d_film_pair = Zeroed(s->d_film_pair, static_cast<size_t>(rows) * 2 * h);
  float* d_receiver = Zeroed(s->d_receiver, static_cast<size_t>(slots) * h);
  float* d_sender = Zeroed(s->d_sender, static_cast<size_t>(slots) * h);
  for (int b = 0; b < rows; ++b) {
    const float* __restrict gamma = code.film_pair.data() + static_cast<size_t>(b) * 2 * h;
    const float* __restrict beta = gamma + h;
    float* __restrict d_gamma = d_film_pair + static_cast<size_t>(b) * 2 * h;
    float* __restrict d_beta = d_gamma + h;
    for (int i = 0; i < n; ++i) {
      const size_t slot = static_cast<size_t>(b) * n + i;
      const float* __restrict d_message = d_layer1_input + slot * in1 + own_w;
      const float* __restrict to = receiver + slot * h;
      float* __restrict to_receiver = d_receiver + slot * h;
      for (int j = 0; j < n; ++j) {
        const float keep = j == i ? 0.0f : share;  // a slot's message leaves out its own pair
        const float* __restrict from = sent + (static_cast<size_t>(b) * n + j) * h;
        float* __restrict to_sender = d_sender + (static_cast<size_t>(b) * n + j) * h;
        PairBackward(h, to, from, gamma, beta, d_message, keep, d_gamma, d_beta, to_receiver, to_sender);
      }
    }
  }
  WeightGradient(slots, h, own_w, d_receiver, h, head.own.data(), own_w, p.dw(kReceiverWeight), own_w);
  BiasGradient(slots, h, d_receiver, p.dw(kReceiverBias));
  WeightGradient(slots, h, sender_w, d_sender, h, head.sender.data(), sender_w, p.dw(kSenderWeight), sender_w);
  float* d_own = Sized(s->d_own, static_cast<size_t>(slots) * own_w);
  InputGradient(slots, h, own_w, d_receiver, h, p.w(kReceiverWeight), own_w, d_own, own_w, 0.0f);
  for (int slot = 0; slot < slots; ++slot) {  // layer1 reads a slot's own features too
    const float* from = d_layer1_input + static_cast<size_t>(slot) * in1;
    float* to = d_own + static_cast<size_t>(slot) * own_w;
    for (int k = 0; k < own_w; ++k) to[k] += from[k];
  }
  float* d_sender_input = Sized(s->d_sender_input, static_cast<size_t>(slots) * sender_w);
  InputGradient(slots, h, sender_w, d_sender, h, p.w(kSenderWeight), sender_w, d_sender_input, sender_w, 0.0f);
}

// Layer 1 over (own, messages) plus the code's share, with FiLM.
void Layer1(const Pass& p, const BlocksCode& code, BlocksHead* head) {
  const int rows = p.rows, n = p.n, h = p.h, in1 = p.in1;
  const size_t slots = static_cast<size_t>(rows) * n;
  float* layer1_output = Sized(head->layer1_output, slots * h);
  // The bias and the code's share first, and the product added to them (as Linear does).
  const float* bias1 = p.w(kLayer1Bias);
  for (size_t slot = 0; slot < slots; ++slot) {
    const float* from_code = code.layer1_code.data() + (slot / n) * h;
    for (int k = 0; k < h; ++k) layer1_output[slot * h + k] = bias1[k] + from_code[k];
  }
  Product(static_cast<int>(slots), h, in1, head->layer1_input.data(), in1, p.w(kLayer1Weight), in1 + p.g, layer1_output, h,
          1.0f);
  float* hidden1 = Sized(head->hidden1, slots * h);
  Film(rows, n, h, code.film1.data(), layer1_output, hidden1);
}
// Its backward, from s.d_hidden1: its FiLM's (s.d_film1), the code's (s.d_code, set) and its
// input's (s.d_layer1_input); the code's share collects each row's slots.
void Layer1Backward(const Pass& p, const BlocksCode& code, const BlocksHead& head, BlocksScratch* s) {
  const int rows = p.rows, n = p.n, h = p.h, g = p.g, in1 = p.in1, slots = p.slots;
  float* d_layer1 = Sized(s->d_layer1, static_cast<size_t>(slots) * h);
  float* d_film1 = Sized(s->d_film1, static_cast<size_t>(rows) * 2 * h);
  FilmBackward(rows, n, h, code.film1.data(), head.layer1_output.data(), head.hidden1.data(), s->d_hidden1.data(), d_layer1,
               d_film1);
  const int ld1 = in1 + g;
  WeightGradient(slots, h, in1, d_layer1, h, head.layer1_input.data(), in1, p.dw(kLayer1Weight), ld1);
  BiasGradient(slots, h, d_layer1, p.dw(kLayer1Bias));
  float* d_layer1_rows = Zeroed(s->d_layer1_rows, static_cast<size_t>(rows) * h);
  for (int slot = 0; slot < slots; ++slot) {
    for (int k = 0; k < h; ++k) d_layer1_rows[(slot / n) * h + k] += d_layer1[slot * h + k];
  }
  WeightGradient(rows, h, g, d_layer1_rows, h, code.code.data(), g, p.dw(kLayer1Weight) + in1, ld1);
  float* d_code = Sized(s->d_code, static_cast<size_t>(rows) * g);
  InputGradient(rows, h, g, d_layer1_rows, h, p.w(kLayer1Weight) + in1, ld1, d_code, g, 0.0f);
  float* d_layer1_input = Sized(s->d_layer1_input, static_cast<size_t>(slots) * in1);
  InputGradient(slots, h, in1, d_layer1, h, p.w(kLayer1Weight), ld1, d_layer1_input, in1, 0.0f);
}

// Layer 2 with FiLM: the block codes.
void Layer2(const Pass& p, const BlocksCode& code, BlocksHead* head) {
  const int rows = p.rows, n = p.n, h = p.h;
  const size_t slots = static_cast<size_t>(rows) * n;
  float* layer2_output = Sized(head->layer2_output, slots * h);
  Linear(static_cast<int>(slots), h, h, head->hidden1.data(), h, p.w(kLayer2Weight), h, p.w(kLayer2Bias), layer2_output, h);
  float* hidden2 = Sized(head->hidden2, slots * h);
  Film(rows, n, h, code.film2.data(), layer2_output, hidden2);
}
// Its backward, from s.d_hidden2: its FiLM's (s.d_film2) and layer 1's output's (s.d_hidden1).
void Layer2Backward(const Pass& p, const BlocksCode& code, const BlocksHead& head, BlocksScratch* s) {
  const int rows = p.rows, n = p.n, h = p.h, slots = p.slots;
  float* d_layer2 = Sized(s->d_layer2, static_cast<size_t>(slots) * h);
  float* d_film2 = Sized(s->d_film2, static_cast<size_t>(rows) * 2 * h);
  FilmBackward(rows, n, h, code.film2.data(), head.layer2_output.data(), head.hidden2.data(), s->d_hidden2.data(), d_layer2,
               d_film2);
  WeightGradient(slots, h, h, d_layer2, h, head.hidden1.data(), h, p.dw(kLayer2Weight), h);
  BiasGradient(slots, h, d_layer2, p.dw(kLayer2Bias));
  float* d_hidden1 = Sized(s->d_hidden1, static_cast<size_t>(slots) * h);
  InputGradient(slots, h, h, d_layer2, h, p.w(kLayer2Weight), h, d_hidden1, h, 0.0f);
}

// best = max(best, slot) elementwise, and best_slot = index where the slot is above (ties stay).
void MaxInto(int h, const float* __restrict slot, int32_t index, float* __restrict best, int32_t* __restrict best_slot) {
  for (int k = 0; k < h; ++k) {  // the index by a mask, so that the loop vectorizes
    const int32_t above = -static_cast<int32_t>(slot[k] > best[k]);
    best_slot[k] = (index & above) | (best_slot[k] & ~above);
  }
  for (int k = 0; k < h; ++k) best[k] = slot[k] > best[k] ? slot[k] : best[k];
}

// Dueling head: each slot's pushes from its code, the value from their maximum.
void DuelingHead(const Pass& p, BlocksHead* head) {
  const int rows = p.rows, n = p.n, h = p.h, dirs = p.dirs, actions = p.actions;
  const size_t slots = static_cast<size_t>(rows) * n;
  const float* hidden2 = head->hidden2.data();
  float* q = Sized(head->q, static_cast<size_t>(rows) * actions);
  Linear(static_cast<int>(slots), dirs, h, hidden2, h, p.w(kAdvantageWeight), h, p.w(kAdvantageBias), q, dirs);
  float* pooled = Sized(head->pooled, static_cast<size_t>(rows) * h);
  int32_t* pooled_slot = Sized(head->pooled_slot, static_cast<size_t>(rows) * h);
  const float* value_weight = p.w(kValueHeadWeight);
  const float value_bias = *p.w(kValueHeadBias);
  for (int b = 0; b < rows; ++b) {
    // The max over slots, slot by slot across the width (the first slot wins ties).
    float* __restrict best = pooled + static_cast<size_t>(b) * h;
    int32_t* __restrict best_slot = pooled_slot + static_cast<size_t>(b) * h;
    std::copy_n(hidden2 + static_cast<size_t>(b) * n * h, h, best);
    std::fill_n(best_slot, h, 0);
    for (int i = 1; i < n; ++i) MaxInto(h, hidden2 + (static_cast<size_t>(b) * n + i) * h, i, best, best_slot);
    float value = value_bias;
    for (int k = 0; k < h; ++k) value += best[k] * value_weight[k];
    float* row = q + static_cast<size_t>(b) * actions;
    float mean = 0.0f;
    for (int a = 0; a < actions; ++a) mean += row[a];
    mean /= static_cast<float>(actions);
    for (int a = 0; a < actions; ++a) row[a] += value - mean;
  }
}
// Its backward, Q = V + A - mean(A): the block codes' gradient into s.d_hidden2.
void DuelingHeadBackward(const Pass& p, const BlocksHead& head, const float* d_q, BlocksScratch* s) {
  const int rows = p.rows, n = p.n, h = p.h, dirs = p.dirs, actions = p.actions, slots = p.slots;
  float* d_advantage = Sized(s->d_advantage, static_cast<size_t>(rows) * actions);
  float* d_hidden2 = Zeroed(s->d_hidden2, static_cast<size_t>(slots) * h);
  const float* value_weight = p.w(kValueHeadWeight);
  float* d_value_weight = p.dw(kValueHeadWeight);
  for (int b = 0; b < rows; ++b) {
    const float* row = d_q + static_cast<size_t>(b) * actions;
    float d_value = 0.0f;
    for (int a = 0; a < actions; ++a) d_value += row[a];
    for (int a = 0; a < actions; ++a) d_advantage[b * actions + a] = row[a] - d_value / static_cast<float>(actions);
    *p.dw(kValueHeadBias) += d_value;
    for (int k = 0; k < h; ++k) {
      d_value_weight[k] += d_value * head.pooled[b * h + k];
      d_hidden2[(static_cast<size_t>(b) * n + head.pooled_slot[b * h + k]) * h + k] += d_value * value_weight[k];
    }
  }
  WeightGradient(slots, dirs, h, d_advantage, dirs, head.hidden2.data(), h, p.dw(kAdvantageWeight), h);
  BiasGradient(slots, dirs, d_advantage, p.dw(kAdvantageBias));
  InputGradient(slots, dirs, h, d_advantage, dirs, p.w(kAdvantageWeight), h, d_hidden2, h, 1.0f);
}

}  // namespace

int BlocksLayout::observation_size() const { return ObservationSize(num_blocks); }

std::array<int64_t, kNumBlocksTensors> BlocksLayout::Sizes() const {
  const int64_t own = kOwnFeatures + attention, sender = kFloatsPerBlock + attention;
  const int64_t h = hidden, g = code, e = embedding, d = attention;
  std::array<int64_t, kNumBlocksTensors> sizes{};
  sizes[kEmbedding] = vocab_size * e;
  sizes[kFlatWeight] = g * flat_stride();
  sizes[kFlatBias] = g;
  sizes[kReceiverWeight] = h * own;
  sizes[kReceiverBias] = h;
  sizes[kSenderWeight] = h * sender;
  sizes[kTokenPositions] = static_cast<int64_t>(place_rows(token_length)) * e;
  sizes[kQueryWeight] = d * kNumColors;
  sizes[kQueryBias] = d;
  sizes[kKeyWeight] = d * e;
  sizes[kKeyBias] = d;
  sizes[kValueWeight] = d * e;
  sizes[kValueBias] = d;
  sizes[kFilmPairWeight] = 2 * h * g;
  sizes[kFilmPairBias] = 2 * h;
  sizes[kLayer1Weight] = h * (own + h + g);
  sizes[kLayer1Bias] = h;
  sizes[kLayer2Weight] = h * h;
  sizes[kLayer2Bias] = h;
  sizes[kFilm1Weight] = 2 * h * g;
  sizes[kFilm1Bias] = 2 * h;
  sizes[kFilm2Weight] = 2 * h * g;
  sizes[kFilm2Bias] = 2 * h;
  sizes[kValueHeadWeight] = h;
  sizes[kValueHeadBias] = 1;
  sizes[kAdvantageWeight] = static_cast<int64_t>(directions) * h;
  sizes[kAdvantageBias] = directions;
  return sizes;
}

HIGHER_KERNEL_ENTRY
void BlocksEncode(const BlocksLayout& layout, const float* weights, const BlocksInput& input, BlocksCode* code) {
  // The batch's tokens up to its longest instruction, each checked against the vocabulary.
  ReadTokens(layout, input, code);
  const Pass p(layout, weights, nullptr, input.rows, code->length);
  // The instruction's code; its tokens' keys and values; what the slots' scores need of the keys.
  InstructionCode(p, code);
  ProjectTokens(p, kKeyWeight, kKeyBias, *code, code->key_table, code->key_place, code->keys);
  ProjectTokens(p, kValueWeight, kValueBias, *code, code->value_table, code->value_place, code->values);
  QueryScores(p, code);
  // The code's FiLM parameters and its share of layer1, the same for every slot of a row.
  CodeFilm(p, code);
}

HIGHER_KERNEL_ENTRY
void BlocksForward(const BlocksLayout& layout, const float* weights, const BlocksInput& input, const BlocksCode& code,
                   BlocksHead* head, const BlocksHead* reads_of) {
  const Pass p(layout, weights, nullptr, input.rows, code.length);
  SlotFeatures(p, input, head);  // each slot's own features and what it sends
  // What each slot reads of the instruction: the other forward's, if its slots had these colours.
  if (reads_of == nullptr || !TakeReads(p, *reads_of, head)) SlotAttention(p, code, head);
  Messages(p, code, head);       // the mean message from the other blocks
  Layer1(p, code, head);         // the block codes, two layers with FiLM
  Layer2(p, code, head);
  DuelingHead(p, head);          // the Q-values
}

HIGHER_KERNEL_ENTRY
void BlocksBackward(const BlocksLayout& layout, const float* weights, const BlocksInput& input, const BlocksCode& code,
                    const BlocksHead& head, const float* d_q, BlocksScratch* scratch, float* grads) {
  const Pass p(layout, weights, grads, input.rows, code.length);
  // The forward's layers in reverse, each passing its input's gradient to the one before.
  DuelingHeadBackward(p, head, d_q, scratch);
  Layer2Backward(p, code, head, scratch);
  Layer1Backward(p, code, head, scratch);
  MessagesBackward(p, code, head, scratch);
  CodeFilmBackward(p, code, scratch);
  SlotAttentionBackward(p, code, head, scratch);
  // The instruction's side: the scores to the keys, keys and values to their tables, the code.
  QueryScoresBackward(p, code, scratch);
  ProjectTokensBackward(p, code, scratch->d_keys.data(), kKeyWeight, kKeyBias, scratch->d_key_table, scratch->d_key_place);
  ProjectTokensBackward(p, code, scratch->d_values.data(), kValueWeight, kValueBias, scratch->d_value_table,
                        scratch->d_value_place);
  InstructionCodeBackward(p, code, scratch);
}

}  // namespace higher
