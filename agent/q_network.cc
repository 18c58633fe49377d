#include "agent/q_network.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "envs/goal.h"
#include "tokenizer/tokenizer.h"

namespace higher {

namespace {

// Per-block inputs of the blocks network: position and colour (kFloatsPerBlock), and the
// pusher relative to the block.
constexpr int kOwnFeatures = kFloatsPerBlock + 2;
// Width of a slot's query and of the instruction tokens' keys and values (slot_attention).
constexpr int kAttentionWidth = 32;

}  // namespace

QNetworkImpl::QNetworkImpl(const AgentConfig& config, const QNetworkShape& shape)
    : dueling_(config.dueling),
      film_(config.film),
      flat_(config.encoder == "flat"),
      bag_(config.encoder == "bag"),
      blocks_(config.state_net == "blocks"),
      slot_attention_(blocks_ && config.slot_attention),
      num_blocks_((shape.observation_size - 2) / kFloatsPerBlock),
      position_scale_(static_cast<float>(config.position_scale)),
      token_length_(shape.token_length) {
  // Instruction encoder
  embedding_ = register_module(
      "embedding", torch::nn::Embedding(torch::nn::EmbeddingOptions(shape.vocab_size, config.embedding_dim)
                                            .padding_idx(0)));
  if (flat_) {
    flat_layer_ = register_module(
        "flat", torch::nn::Linear(shape.token_length * config.embedding_dim, config.gru_hidden));
  } else if (bag_) {
    flat_layer_ = register_module("bag", torch::nn::Linear(config.embedding_dim, config.gru_hidden));
  } else {
    gru_ = register_module(
        "gru", torch::nn::GRU(torch::nn::GRUOptions(config.embedding_dim, config.gru_hidden).batch_first(true)));
  }
  observation_scale_ = register_buffer(
      "observation_scale",
      torch::tensor(ObservationScale(shape.observation_size, static_cast<float>(config.position_scale))));

  // State network and head
  const int h = config.hidden;
  int head_outputs = shape.num_actions;
  int layer1_inputs = shape.observation_size + config.gru_hidden;
  if (blocks_) {
    if (num_blocks_ < 1 || ObservationSize(num_blocks_) != shape.observation_size ||
        shape.num_actions % num_blocks_ != 0) {
      throw std::invalid_argument("agent.state_net \"blocks\": needs the push world's observations (" +
                                  std::to_string(kFloatsPerBlock) + " floats per block, then the pusher), got " +
                                  std::to_string(shape.observation_size) + " floats and " +
                                  std::to_string(shape.num_actions) + " actions");
    }
    head_outputs = shape.num_actions / num_blocks_;
    const int context = slot_attention_ ? kAttentionWidth : 0;  // each slot's read of the instruction
    layer1_inputs = kOwnFeatures + context + h + config.gru_hidden;
    pair_receiver_ = register_module("pair_receiver", torch::nn::Linear(kOwnFeatures + context, h));
    pair_sender_ = register_module(
        "pair_sender", torch::nn::Linear(torch::nn::LinearOptions(kFloatsPerBlock + context, h).bias(false)));
    if (config.colour_free_code) {
      if (!slot_attention_ || shape.colour_tokens.size() != kNumColors) {
        throw std::invalid_argument(
            "agent.colour_free_code needs slot_attention and a tokenizer with one piece per colour word");
      }
      std::vector<int64_t> map(shape.vocab_size);
      for (int id = 0; id < shape.vocab_size; ++id) map[id] = id;
      for (int32_t id : shape.colour_tokens) map.at(id) = kUnkId;
      code_token_map_ = register_buffer("code_token_map", torch::tensor(map));
    }
    if (slot_attention_ && bag_) {
      // What stands one and two tokens before a token, per vocabulary id: rows [0, V) and [V, 2V).
      token_context_ = register_parameter(
          "token_context", 0.1 * torch::randn({2 * shape.vocab_size, config.embedding_dim}));
    } else if (slot_attention_) {
      token_positions_ = register_parameter(
          "token_positions", 0.1 * torch::randn({shape.token_length, config.embedding_dim}));
    }
    if (slot_attention_) {
      query_ = register_module("query", torch::nn::Linear(kNumColors, kAttentionWidth));
      key_ = register_module("key", torch::nn::Linear(config.embedding_dim, kAttentionWidth));
      value_token_ = register_module("value_token", torch::nn::Linear(config.embedding_dim, kAttentionWidth));
    }
    film_pair_ = register_module("film_pair", torch::nn::Linear(config.gru_hidden, 2 * h));
  }
  layer1_ = register_module("layer1", torch::nn::Linear(layer1_inputs, h));
  layer2_ = register_module("layer2", torch::nn::Linear(h, h));
  film1_ = register_module("film1", torch::nn::Linear(config.gru_hidden, 2 * h));
  film2_ = register_module("film2", torch::nn::Linear(config.gru_hidden, 2 * h));
  value_ = register_module("value", torch::nn::Linear(h, 1));
  advantage_ = register_module("advantage", torch::nn::Linear(h, head_outputs));
}

torch::Tensor InstructionTokens(const int32_t* tokens, const int32_t* lengths, int n, int token_length,
                                torch::Tensor* length_tensor) {
  int longest = 1;
  for (int i = 0; i < n; ++i) longest = std::max(longest, static_cast<int>(lengths[i]));
  longest = std::min(longest, token_length);
  *length_tensor = torch::from_blob(const_cast<int32_t*>(lengths), {n}, torch::kInt32).to(torch::kInt64);
  return torch::from_blob(const_cast<int32_t*>(tokens), {n, token_length}, torch::kInt32)
      .narrow(1, 0, longest)
      .to(torch::kInt64);
}

double QNetworkImpl::ForwardMatmulFlops(int64_t rows, int64_t tokens) const {
  // Each layer's multiply-adds per row it is applied to, times those rows.
  auto layer = [](const torch::nn::Linear& linear, double applied_rows, int64_t inputs = -1) {
    if (linear.is_empty()) return 0.0;
    const double in = static_cast<double>(inputs >= 0 ? inputs : linear->weight.size(1));
    return 2.0 * applied_rows * in * static_cast<double>(linear->weight.size(0));
  };
  const double b = static_cast<double>(rows), t = static_cast<double>(tokens);
  const int64_t code_width = film1_->weight.size(1);
  double flops = flat_ ? layer(flat_layer_, b, tokens * embedding_->weight.size(1)) : 0.0;
  if (bag_) flops += layer(flat_layer_, b);
  if (!flat_ && !bag_) {
    const double hidden = static_cast<double>(gru_->options.hidden_size());
    flops += 2.0 * b * t * 3 * hidden * (static_cast<double>(gru_->options.input_size()) + hidden);
  }
  flops += layer(film1_, b) + layer(film2_, b) + layer(value_, b);
  if (!blocks_) return flops + layer(layer1_, b) + layer(layer2_, b) + layer(advantage_, b);
  const double slots = b * num_blocks_;
  flops += layer(pair_receiver_, slots) + layer(pair_sender_, slots) + layer(film_pair_, b);
  flops += layer(layer1_, slots, layer1_->weight.size(1) - code_width) + layer(layer1_, b, code_width);
  flops += layer(layer2_, slots) + layer(advantage_, slots);
  if (slot_attention_) {
    // The vocabulary, and the positions or (bag) the vocabulary as a token's two predecessors.
    const double vocabulary = static_cast<double>(embedding_->weight.size(0));
    const double table_rows = vocabulary + (bag_ ? 2 * vocabulary : t);
    flops += layer(key_, table_rows) + layer(value_token_, table_rows);
    flops += 2.0 * b * t * kAttentionWidth * kNumColors;  // keys onto the colours
    flops += 2.0 * slots * t * (kNumColors + kAttentionWidth);  // scores and the weighted values
  }
  return flops;
}

bool QNetworkImpl::KernelLayout(BlocksLayout* layout) const {
  if (!blocks_ || !slot_attention_ || !(flat_ || bag_) || !film_ || !dueling_) return false;
  // Parameter names in BlocksTensor order.
  static const char* const kNames[kNumBlocksTensors] = {
      "embedding.weight", "flat.weight",       "flat.bias",        "pair_receiver.weight", "pair_receiver.bias",
      "pair_sender.weight", "token_positions", "query.weight",     "query.bias",           "key.weight",
      "key.bias",         "value_token.weight", "value_token.bias", "film_pair.weight",     "film_pair.bias",
      "layer1.weight",    "layer1.bias",       "layer2.weight",    "layer2.bias",          "film1.weight",
      "film1.bias",       "film2.weight",      "film2.bias",       "value.weight",         "value.bias",
      "advantage.weight", "advantage.bias"};
  BlocksLayout out;
  out.bag = bag_;
  out.num_blocks = num_blocks_;
  out.vocab_size = static_cast<int>(embedding_->weight.size(0));
  out.embedding = static_cast<int>(embedding_->weight.size(1));
  out.token_length = static_cast<int>(bag_ ? token_length_ : token_positions_.size(0));
  out.code = static_cast<int>(flat_layer_->weight.size(0));
  out.hidden = static_cast<int>(layer2_->weight.size(0));
  out.directions = static_cast<int>(advantage_->weight.size(0));
  out.attention = static_cast<int>(key_->weight.size(0));
  const torch::Tensor scale = observation_scale_.contiguous();
  out.observation_scale.assign(scale.data_ptr<float>(), scale.data_ptr<float>() + scale.numel());
  out.code_tokens.resize(out.vocab_size);
  for (int id = 0; id < out.vocab_size; ++id) {
    out.code_tokens[id] = code_token_map_.defined() ? static_cast<int32_t>(code_token_map_[id].item<int64_t>()) : id;
  }
  const auto sizes = out.Sizes();
  std::array<bool, kNumBlocksTensors> found{};
  for (const auto& item : named_parameters()) {
    // bag's layer and context table stand where flat's layer and the positions would.
    const std::string key = !bag_                              ? item.key()
                            : item.key() == "bag.weight"       ? "flat.weight"
                            : item.key() == "bag.bias"         ? "flat.bias"
                            : item.key() == "token_context"    ? "token_positions"
                                                               : item.key();
    const auto name = std::find_if(std::begin(kNames), std::end(kNames), [&](const char* n) { return key == n; });
    if (name == std::end(kNames)) throw std::logic_error("blocks kernel: no place for parameter " + item.key());
    const int index = static_cast<int>(name - std::begin(kNames));
    if (item.value().numel() != sizes[index]) {
      throw std::logic_error("blocks kernel: parameter " + item.key() + " has " + std::to_string(item.value().numel()) +
                             " elements, the kernel expects " + std::to_string(sizes[index]));
    }
    out.offset[index] = out.size;
    out.size += item.value().numel();
    found[index] = true;
  }
  if (std::find(found.begin(), found.end(), false) != found.end()) {
    throw std::logic_error("blocks kernel: the network lacks a parameter the kernel reads");
  }
  *layout = std::move(out);
  return true;
}

InstructionCode InstructionCode::Detached() const {
  InstructionCode out{code.detach(), keys, values, padding};
  if (keys.defined()) {
    out.keys = keys.detach();
    out.values = values.detach();
  }
  return out;
}

InstructionCode QNetworkImpl::EncodeInstruction(const torch::Tensor& tokens, const torch::Tensor& lengths) {
  InstructionCode out;
  // What the code reads: the tokens' embeddings [B, L, E], or with colour_free_code those of
  // the tokens with every colour word as <unk>, so that which blocks are meant reaches the
  // slots through attention alone.
  const torch::Tensor coded = embedding_->forward(
      code_token_map_.defined() ? code_token_map_.index_select(0, tokens.flatten()).view_as(tokens) : tokens);
  if (flat_) {
    // Every position's embedding through one layer. Positions past the batch's longest
    // instruction would be zeros, so only the weights of the positions present are used.
    const torch::Tensor weight = flat_layer_->weight.narrow(1, 0, tokens.size(1) * coded.size(2));
    out.code = torch::relu(torch::nn::functional::linear(coded.flatten(1), weight, flat_layer_->bias));
  } else if (bag_) {
    // The sum of the tokens' embeddings (padding's is zero) through one layer: the same code
    // for any order of the same words.
    out.code = torch::relu(flat_layer_->forward(coded.sum(1)));
  } else {
    // The GRU output at each instruction's last real token (padding after it is ignored).
    const torch::Tensor outputs = std::get<0>(gru_->forward(coded));
    const torch::Tensor last = (lengths - 1).clamp_min(0).view({-1, 1, 1}).expand({-1, 1, outputs.size(2)});
    out.code = outputs.gather(1, last).squeeze(1);
  }
  if (slot_attention_ && bag_) {
    // Keys and values of each token with the two tokens before it ("push the red", "of the
    // blue"): whose a colour word is, read from its neighbours, not from its place. The
    // neighbours are read as the code reads them (colour words as <unk> with colour_free_code),
    // so that only a colour word itself says a colour: "blue block push" in the fronted order
    // must not make "push" a word about blue. Projected per vocabulary id once, then looked up
    // and summed per token, as below.
    const int64_t rows = tokens.size(0), length = tokens.size(1), vocabulary = embedding_->weight.size(0);
    const torch::Tensor neighbours =
        code_token_map_.defined() ? code_token_map_.index_select(0, tokens.flatten()).view_as(tokens) : tokens;
    auto before = [&](int64_t k) {  // the id k tokens back, 0 (padding) before the start
      if (k >= length) return torch::zeros_like(neighbours);
      return torch::cat({torch::zeros({rows, k}, neighbours.options()), neighbours.narrow(1, 0, length - k)}, 1);
    };
    const torch::Tensor previous = before(1).flatten(), second = before(2).flatten() + vocabulary;
    auto project = [&](const torch::nn::Linear& layer) {
      const torch::Tensor own = torch::nn::functional::linear(embedding_->weight, layer->weight, layer->bias);
      const torch::Tensor context = torch::nn::functional::linear(token_context_, layer->weight);  // [2V, d]
      return (own.index_select(0, tokens.flatten()) + context.index_select(0, previous) +
              context.index_select(0, second))
          .view({rows, length, -1});
    };
    out.keys = project(key_);
    out.values = project(value_token_);
    out.padding = tokens.eq(0);
  } else if (slot_attention_) {
    // Keys and values of each token, with its position: a colour word's place says whose it is.
    // A key is linear in (embedding + position), so the vocabulary's and the positions' keys
    // are projected once and each token's is looked up and summed: the same values as
    // projecting every token of the batch, for a vocabulary's rows instead of B x L.
    const int64_t length = tokens.size(1);
    const torch::Tensor positions = token_positions_.narrow(0, 0, length);
    auto project = [&](const torch::nn::Linear& layer) {
      const torch::Tensor vocabulary = torch::nn::functional::linear(embedding_->weight, layer->weight);  // [V, d]
      const torch::Tensor placed = torch::nn::functional::linear(positions, layer->weight, layer->bias);  // [L, d]
      return vocabulary.index_select(0, tokens.flatten()).view({tokens.size(0), length, -1}) + placed.unsqueeze(0);
    };
    out.keys = project(key_);
    out.values = project(value_token_);
    out.padding = tokens.eq(0);
  }
  return out;
}

namespace {

// FiLM: features scaled by (1 + gamma) and shifted by beta, both from the instruction; the
// parameters broadcast over any middle dimensions of the features.
torch::Tensor Film(bool enabled, const torch::Tensor& features, const torch::Tensor& parameters) {
  if (!enabled) return torch::relu(features);
  const auto halves = parameters.chunk(2, -1);
  return torch::relu(features * (1 + halves[0]) + halves[1]);
}

// Dueling combination over the last dimension: Q = V + A − mean(A).
torch::Tensor Duel(bool dueling, const torch::Tensor& value, const torch::Tensor& advantage) {
  if (!dueling) return advantage;
  return value + advantage - advantage.mean(-1, true);
}

}  // namespace

torch::Tensor QNetworkImpl::Head(const torch::Tensor& observations, const InstructionCode& instruction) {
  return blocks_ ? BlocksHead(observations, instruction) : MlpHead(observations, instruction.code);
}

torch::Tensor QNetworkImpl::MlpHead(const torch::Tensor& observations, const torch::Tensor& codes) {
  torch::Tensor x = Film(film_, layer1_->forward(torch::cat({observations * observation_scale_, codes}, 1)),
                         film1_->forward(codes));
  x = Film(film_, layer2_->forward(x), film2_->forward(codes));
  return Duel(dueling_, value_->forward(x), advantage_->forward(x));
}

torch::Tensor QNetworkImpl::BlocksHead(const torch::Tensor& observations, const InstructionCode& instruction) {
  const torch::Tensor& codes = instruction.code;
  const int64_t batch = observations.size(0);
  // Any block count: the weights are shared over slots, the rows' width gives their count.
  const int64_t width = observations.size(1), n = BlockCountOf(static_cast<int>(width));
  const torch::Tensor x =
      observations * (width == observation_scale_.size(0)
                          ? observation_scale_
                          : torch::tensor(ObservationScale(static_cast<int>(width), position_scale_)));

  // Each slot's own features: position, colour, and the pusher relative to it.
  const torch::Tensor slots = x.narrow(1, 0, n * kFloatsPerBlock).view({batch, n, kFloatsPerBlock});
  const torch::Tensor positions = slots.narrow(2, 0, 2);
  const torch::Tensor colours = slots.narrow(2, 2, kNumColors);
  const torch::Tensor pusher = x.narrow(1, n * kFloatsPerBlock, 2).unsqueeze(1);
  torch::Tensor own = torch::cat({slots, pusher - positions}, 2);  // [B, n, kOwnFeatures]
  torch::Tensor sender_input = slots;

  // Slot attention: each slot's colour queries the instruction's tokens; what it reads (is my
  // colour named, and where) joins the slot's features, its own and those it sends.
  if (slot_attention_) {
    // The query is linear in the colour, q = W c + b, so q . k = c . (W^T k) + b . k: each
    // token's key is projected onto the colours once, [B, L, colours], and a slot's scores are
    // its colour's weights over that. No batched matmul: CPU torch runs one as a small matrix
    // product per row of the batch, which cost more than the arithmetic (docs/performance-history.md).
    const torch::Tensor& keys = instruction.keys;
    const torch::Tensor colour_scores = torch::matmul(keys, query_->weight);          // [B, L, colours]
    const torch::Tensor bias_scores = torch::matmul(keys, query_->bias).unsqueeze(1);  // [B, 1, L]
    torch::Tensor scores = ((colours.unsqueeze(2) * colour_scores.unsqueeze(1)).sum(3) + bias_scores) /
                           std::sqrt(double{kAttentionWidth});
    scores = scores.masked_fill(instruction.padding.unsqueeze(1), -1e9);  // [B, n, L]
    const torch::Tensor context =
        (torch::softmax(scores, 2).unsqueeze(3) * instruction.values.unsqueeze(1)).sum(2);  // [B, n, d]
    own = torch::cat({own, context}, 2);
    sender_input = torch::cat({slots, context}, 2);
  }

  // Messages: receiver i (dim 1) reads each other block j (dim 2) through one layer over
  // (own_i, p_j - p_i, colour_j). That layer is linear in own_i plus linear in (p_j, colour_j),
  // the slot's own first 7 floats, so it is computed per block and summed over pairs, which
  // costs n instead of n^2 rows. The mean over j != i keeps slot order irrelevant.
  const torch::Tensor receiver = pair_receiver_->forward(own).unsqueeze(2);  // [B, i, 1, h]
  const torch::Tensor sender = pair_sender_->forward(sender_input).unsqueeze(1);  // [B, 1, j, h]
  const torch::Tensor film_codes = codes.unsqueeze(1);
  torch::Tensor messages = Film(film_, receiver + sender, film_pair_->forward(film_codes).unsqueeze(1));
  const torch::Tensor own_messages = messages.diagonal(0, 1, 2).transpose(1, 2);  // i = j: [B, n, h]
  messages = (messages.sum(2) - own_messages) / static_cast<double>(std::max<int64_t>(n - 1, 1));

  // Block codes, then each slot's pushes from its own code; the value from all of them.
  // layer1 reads (own, messages, instruction code); the code's part is the same for every slot
  // of a row, so it is computed once per row and broadcast over the slots.
  const torch::Tensor& weight1 = layer1_->weight;
  const int64_t slot_inputs = weight1.size(1) - codes.size(1);
  torch::Tensor h = torch::nn::functional::linear(torch::cat({own, messages}, 2), weight1.narrow(1, 0, slot_inputs),
                                                  layer1_->bias) +
                    torch::nn::functional::linear(film_codes, weight1.narrow(1, slot_inputs, codes.size(1)));
  h = Film(film_, h, film1_->forward(film_codes));
  h = Film(film_, layer2_->forward(h), film2_->forward(film_codes));
  const torch::Tensor advantage = advantage_->forward(h).flatten(1);  // [B, n * directions], slot-major
  const torch::Tensor value = value_->forward(std::get<0>(h.max(1)));  // [B, 1]
  return Duel(dueling_, value, advantage);
}

}  // namespace higher
