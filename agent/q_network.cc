#include "agent/q_network.h"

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
      blocks_(config.state_net == "blocks"),
      slot_attention_(blocks_ && config.slot_attention),
      token_length_(shape.token_length),
      num_blocks_((shape.observation_size - 2) / kFloatsPerBlock) {
  // Instruction encoder
  embedding_ = register_module(
      "embedding", torch::nn::Embedding(torch::nn::EmbeddingOptions(shape.vocab_size, config.embedding_dim)
                                            .padding_idx(0)));
  if (flat_) {
    flat_layer_ = register_module(
        "flat", torch::nn::Linear(shape.token_length * config.embedding_dim, config.gru_hidden));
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
    if (slot_attention_) {
      token_positions_ = register_parameter(
          "token_positions", 0.1 * torch::randn({shape.token_length, config.embedding_dim}));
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
  const torch::Tensor embedded = embedding_->forward(tokens);  // [B, L, E]
  // What the code reads: the tokens, or with colour_free_code the tokens with every colour word
  // as <unk>, so that which blocks are meant reaches the slots through attention alone.
  torch::Tensor coded = embedded;
  if (code_token_map_.defined()) {
    coded = embedding_->forward(code_token_map_.index_select(0, tokens.flatten()).view_as(tokens));
  }
  if (flat_) {
    // Every position's embedding, padded to the full length, through one layer.
    const torch::Tensor padded = torch::constant_pad_nd(coded, {0, 0, 0, token_length_ - tokens.size(1)}, 0);
    out.code = torch::relu(flat_layer_->forward(padded.flatten(1)));
  } else {
    // The GRU output at each instruction's last real token (padding after it is ignored).
    const torch::Tensor outputs = std::get<0>(gru_->forward(coded));
    const torch::Tensor last = (lengths - 1).clamp_min(0).view({-1, 1, 1}).expand({-1, 1, outputs.size(2)});
    out.code = outputs.gather(1, last).squeeze(1);
  }
  if (slot_attention_) {
    // Keys and values of each token, with its position: a colour word's place says whose it is.
    const torch::Tensor placed = embedded + token_positions_.narrow(0, 0, tokens.size(1)).unsqueeze(0);
    out.keys = key_->forward(placed);
    out.values = value_token_->forward(placed);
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
  const int64_t n = num_blocks_;
  const torch::Tensor x = observations * observation_scale_;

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
    const torch::Tensor queries = query_->forward(colours);                                   // [B, n, d]
    torch::Tensor scores = torch::matmul(queries, instruction.keys.transpose(1, 2)) / std::sqrt(double{kAttentionWidth});
    scores = scores.masked_fill(instruction.padding.unsqueeze(1), -1e9);                     // [B, n, L]
    const torch::Tensor context = torch::matmul(torch::softmax(scores, 2), instruction.values);  // [B, n, d]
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
  const torch::Tensor others = (1 - torch::eye(n, observations.options())).view({1, n, n, 1});
  messages = (messages * others).sum(2) / static_cast<double>(std::max<int64_t>(n - 1, 1));

  // Block codes, then each slot's pushes from its own code; the value from all of them.
  torch::Tensor h = torch::cat({own, messages, film_codes.expand({batch, n, codes.size(1)})}, 2);
  h = Film(film_, layer1_->forward(h), film1_->forward(film_codes));
  h = Film(film_, layer2_->forward(h), film2_->forward(film_codes));
  const torch::Tensor advantage = advantage_->forward(h).flatten(1);  // [B, n * directions], slot-major
  const torch::Tensor value = value_->forward(std::get<0>(h.max(1)));  // [B, 1]
  return Duel(dueling_, value, advantage);
}

}  // namespace higher
