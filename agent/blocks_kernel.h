// The default Q-network (q_network.h: blocks state network with slot attention, flat or bag
// instruction encoder, FiLM and a dueling head) as BLAS products and plain loops, forward and
// backward, for the learner's update. libtorch spent four fifths of an update of this small
// network on per-operation work rather than arithmetic (docs/performance.md); here an update is
// a few dozen matrix products on buffers that are reused. The arithmetic is QNetworkImpl's,
// checked against it (tests/agent/blocks_kernel_test.cc). No torch in this file: the learner
// hands it pointers into its flat parameter and gradient tensors.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace higher {

// The network's parameters, in the order the learner finds them by name.
enum BlocksTensor {
  kEmbedding,        // [V, E]
  kFlatWeight,       // [G, token_length * E], with bag [G, E]
  kFlatBias,         // [G]
  kReceiverWeight,   // [h, own]
  kReceiverBias,     // [h]
  kSenderWeight,     // [h, sender]
  kTokenPositions,   // [token_length, E], with bag the context table [2V, E]
  kQueryWeight,      // [d, colours]
  kQueryBias,        // [d]
  kKeyWeight,        // [d, E]
  kKeyBias,          // [d]
  kValueWeight,      // [d, E]
  kValueBias,        // [d]
  kFilmPairWeight,   // [2h, G]
  kFilmPairBias,     // [2h]
  kLayer1Weight,     // [h, own + h + G]
  kLayer1Bias,       // [h]
  kLayer2Weight,     // [h, h]
  kLayer2Bias,       // [h]
  kFilm1Weight,      // [2h, G]
  kFilm1Bias,        // [2h]
  kFilm2Weight,      // [2h, G]
  kFilm2Bias,        // [2h]
  kValueHeadWeight,  // [1, h]
  kValueHeadBias,    // [1]
  kAdvantageWeight,  // [directions, h]
  kAdvantageBias,    // [directions]
  kNumBlocksTensors
};

// The network's sizes, and where each parameter starts in a flat parameter vector (the same
// offsets hold for its gradient vector and for the target network's parameters).
struct BlocksLayout {
  int num_blocks = 0;    // n block slots in an observation
  int vocab_size = 0;    // V
  int token_length = 0;  // padded instruction length (rows of the positions table)
  int embedding = 0;     // E
  int code = 0;          // G, the instruction code's width
  int hidden = 0;        // h
  int directions = 0;    // pushes per slot
  int attention = 0;     // d, width of queries, keys and values
  bool bag = false;      // encoder "bag": the code from the sum of the embeddings, keys from the two tokens before
  std::vector<float> observation_scale;  // [D], AgentConfig::position_scale
  std::vector<int32_t> code_tokens;      // [V]: the id the code reads per token id (colour_free_code)
  std::array<int64_t, kNumBlocksTensors> offset{};
  int64_t size = 0;      // floats in all parameters

  int observation_size() const;
  int num_actions() const { return num_blocks * directions; }
  // For a batch whose longest instruction has `length` tokens: the place table's rows (the
  // positions, or with bag the context table's 2V), the table the key and value biases are
  // added to once per row (the places, or with bag the vocabulary's), and the code's input width
  // and its weight's row stride.
  int place_rows(int length) const { return bag ? 2 * vocab_size : length; }
  int bias_rows(int length) const { return bag ? vocab_size : length; }
  int flat_width(int length) const { return bag ? embedding : length * embedding; }
  int flat_stride() const { return bag ? embedding : token_length * embedding; }
  // The numbers of elements each parameter must have, for the learner to check its network.
  std::array<int64_t, kNumBlocksTensors> Sizes() const;
};

// A batch's inputs: rows of observations and of instruction ids (padded with 0).
struct BlocksInput {
  int rows = 0;
  const float* observations = nullptr;  // [rows, D]
  const int32_t* tokens = nullptr;      // [rows, token_stride]
  const int32_t* lengths = nullptr;     // [rows]
  int token_stride = 0;
};

// An encoded instruction batch and what its backward needs. Buffers keep their capacity between
// calls.
struct BlocksCode {
  int rows = 0, length = 0;  // the batch's longest instruction, at most token_length
  std::vector<int32_t> tokens, code_tokens;  // [rows, length]
  std::vector<float> flat_input;     // [rows, length * E]: embeddings the code reads (bag: [rows, E], their sum)
  std::vector<float> code;           // [rows, G], after relu
  std::vector<float> key_table, value_table;  // [V, d]: the vocabulary's keys and values
  std::vector<float> key_place, value_place;  // [length, d]: the positions', with the biases (bag: [2V, d], the context's)
  std::vector<float> keys, values;   // [rows, length, d]
  std::vector<float> token_scores;   // [rows, 1 + colours, length]: keys onto the query's bias, then its colour weights
  std::vector<float> film_pair, film1, film2;  // [rows, 2h]: (gamma, beta) per FiLM
  std::vector<float> layer1_code;    // [rows, h]: the code's share of layer1
};

// One forward of the state network and head, kept for the backward.
struct BlocksHead {
  std::vector<float> colours;         // [rows, n, colours]
  std::vector<float> attention;       // [rows, n, length]: softmax weights
  std::vector<float> own, sender;     // [rows, n, own] and [rows, n, sender] inputs
  std::vector<float> receiver, sent;  // [rows, n, h]: the message layer's two parts (its pairs are recomputed from them)
  std::vector<float> layer1_input;    // [rows, n, own + h]
  std::vector<float> layer1_output, hidden1;  // [rows, n, h]: before FiLM, after FiLM and relu
  std::vector<float> layer2_output, hidden2;  // [rows, n, h]
  std::vector<float> pooled;          // [rows, h]: max over slots
  std::vector<int32_t> pooled_slot;   // [rows, h]: which slot gave it
  std::vector<float> q;               // [rows, A]
};

// Scratch for the backward (kept between calls).
struct BlocksScratch {
  std::vector<float> d_hidden2, d_layer2, d_hidden1, d_layer1, d_layer1_input;
  std::vector<float> d_receiver, d_sender;
  std::vector<float> d_own, d_sender_input, d_context, d_scores, d_colour_scores, d_bias_scores;
  std::vector<float> d_keys, d_values, d_key_table, d_value_table, d_key_place, d_value_place;
  std::vector<float> d_code, d_code_pre, d_flat_input, d_film_pair, d_film1, d_film2, d_layer1_rows, d_advantage;
};

// Encodes the input's instructions with the parameters at `weights` (layout.offset applies).
void BlocksEncode(const BlocksLayout& layout, const float* weights, const BlocksInput& input, BlocksCode* code);

// Q-values [rows, A] into head->q, for the input's observations and an encoding of its rows.
// `reads_of`: a forward of the same weights and code (a transition's state, for its next
// state's), whose reads of the instruction are taken over when every slot's colour is the same
// in both, since what a slot reads depends on nothing else. Otherwise they are computed.
void BlocksForward(const BlocksLayout& layout, const float* weights, const BlocksInput& input, const BlocksCode& code,
                   BlocksHead* head, const BlocksHead* reads_of = nullptr);

// Adds to `grads` (same layout) the gradient of sum(d_q * Q) over the parameters, for the
// forward that filled `code` and `head`.
void BlocksBackward(const BlocksLayout& layout, const float* weights, const BlocksInput& input, const BlocksCode& code,
                    const BlocksHead& head, const float* d_q, BlocksScratch* scratch, float* grads);

}  // namespace higher
