// The instruction generator's network in torch (models.cc keeps its parameters, optimizer and
// archive; the goal decoder's training and scoring run in instruction_gen/goal_kernel.h, which
// the tests check against this network's Encode and GoalLogits).
#pragma once

#include <torch/torch.h>

#include <array>
#include <string>
#include <vector>

#include "envs/goal.h"
#include "instruction_gen/config.h"
#include "instruction_gen/goal_kernel.h"
#include "instruction_gen/linear_beside_shared.h"

namespace higher {

// Positions are metres within +-0.4 while colours are one-hot: positions scaled to about +-1.6.
constexpr float kPositionScale = 4.0f;

// What the encoders read: both states and what changed between them.
inline torch::Tensor StatePair(const torch::Tensor& starts, const torch::Tensor& states) {
  const torch::Tensor scale = torch::tensor(ObservationScale(static_cast<int>(starts.size(1)), kPositionScale));
  const torch::Tensor a = starts * scale, b = states * scale;
  return torch::cat({a, b, b - a}, 1);
}

// A shared MLP encodes each block (its start and end position, its move, its colour), and their
// max-pool codes the scene; with pair codes (pair_codes, or the goal decoder) a second MLP
// encodes each ordered pair of blocks (where one is from the other at the start and now, and
// both colours). The goal decoder scores every goal from those codes (GoalLogits); the text
// decoder is a GRU that starts from the scene's code and attends, at every step, over the block
// codes and apart over the pair codes, so naming a block's colour and then its place reads one
// block instead of untangling slots from a flat vector. No weight depends on the block count:
// a forward reads its rows' count from their width (the rows of one count at a time).
class GeneratorNetImpl : public torch::nn::Module {
 public:
  GeneratorNetImpl(const GeneratorConfig& c, int vocab_size) {
    encoder2_ = register_module("encoder2", torch::nn::Linear(c.hidden, c.hidden));
    block1_ = register_module("block1", torch::nn::Linear(3 * kFloatsPerBlock, c.hidden));
    block2_ = register_module("block2", torch::nn::Linear(c.hidden, c.hidden));
    if (c.decoder != "goal") embedding_ = register_module("embedding", torch::nn::Embedding(vocab_size, c.embedding_dim));
    hidden_ = c.hidden;
    const bool pairs = c.pair_codes || c.decoder == "goal";
    attended_ = (pairs ? 2 : 1) * c.hidden;
    if (c.decoder == "goal") {
      relation_head1_ = register_module("relation_head1", torch::nn::Linear(2 * c.hidden, c.hidden));
      relation_head2_ = register_module("relation_head2", torch::nn::Linear(c.hidden, kScoresPerPair));
      region_head1_ = register_module("region_head1", torch::nn::Linear(2 * c.hidden, c.hidden));
      region_head2_ = register_module("region_head2", torch::nn::Linear(c.hidden, kNumRegions));
      if (c.describe_nothing) nothing_head_ = register_module("nothing_head", torch::nn::Linear(c.hidden, 1));
    } else if (c.input_feeding) {
      cell_ = register_module("cell", torch::nn::GRUCell(torch::nn::GRUCellOptions(
                                          c.embedding_dim + c.hidden + attended_, c.hidden)));
    } else {
      gru_ = register_module(
          "gru", torch::nn::GRU(torch::nn::GRUOptions(c.embedding_dim + c.hidden, c.hidden).batch_first(true)));
    }
    if (c.decoder != "goal") output_ = register_module("output", torch::nn::Linear(c.hidden + attended_, vocab_size));
    if (pairs) {
      for (int n = 2; n <= kMaxBlocks; ++n) {
        std::vector<int64_t> first, second;
        for (int i = 0; i < n; ++i) {
          for (int j = 0; j < n; ++j) {
            if (i != j) first.push_back(i), second.push_back(j);
          }
        }
        pair_first_[n] = torch::tensor(first, torch::kInt64);
        pair_second_[n] = torch::tensor(second, torch::kInt64);
      }
      pair_geometry_ = c.pair_geometry;
      const int per_state = pair_geometry_ ? kPairGeometry : 2;
      pair1_ = register_module("pair1", torch::nn::Linear(2 * per_state + 2 * kNumColors, c.hidden));
      pair2_ = register_module("pair2", torch::nn::Linear(c.hidden, c.hidden));
      if (c.colour_keys && c.decoder != "goal") pair_key_ = register_module("pair_key", torch::nn::Linear(2 * kNumColors, c.hidden));
    }
    if (c.colour_keys && c.decoder != "goal") block_key_ = register_module("block_key", torch::nn::Linear(kNumColors, c.hidden));
  }

  struct Code {
    torch::Tensor pair;    // [B, H], also the first hidden state
    torch::Tensor blocks;  // [B, n, H]
    torch::Tensor pairs;   // [B, n(n-1), H] with pair_codes, else undefined
    // What the attention matches its query against: the codes, plus with colour_keys a
    // projection of the colours (each block's; each pair's first and second).
    torch::Tensor block_keys, pair_keys;
    Code Repeated(int copies) const {
      auto repeat = [&](const torch::Tensor& t) { return t.defined() ? t.repeat_interleave(copies, 0) : t; };
      return {repeat(pair), repeat(blocks), repeat(pairs), repeat(block_keys), repeat(pair_keys)};
    }
  };
  // [B, 3D] (start, state, change) of rows of one block count -> codes.
  Code Encode(const torch::Tensor& pair) {
    const int64_t batch = pair.size(0), D = pair.size(1) / 3;
    const int n = BlockCountOf(static_cast<int>(D));
    // Each block's floats in the three parts, side by side: [B, n, 3 * kFloatsPerBlock].
    std::vector<torch::Tensor> parts;
    for (int part = 0; part < 3; ++part) {
      parts.push_back(pair.narrow(1, part * D, n * kFloatsPerBlock).view({batch, n, kFloatsPerBlock}));
    }
    Code code;
    code.blocks = torch::relu(block2_->forward(torch::relu(block1_->forward(torch::cat(parts, 2)))));
    const torch::Tensor colours = parts[1].narrow(2, 2, kNumColors);
    code.block_keys = block_key_ ? code.blocks + block_key_->forward(colours) : code.blocks;
    if (pair1_) {
      // Where the first block is from the second, at the start and now: the offset, its length
      // and its direction. Relations are a cone around a direction within a distance, so with
      // the length and direction as inputs each limit is one threshold of one input.
      auto geometry = [&](const torch::Tensor& part) {
        const torch::Tensor positions = part.narrow(2, 0, 2);
        const torch::Tensor offset = positions.index_select(1, pair_first_[n]) - positions.index_select(1, pair_second_[n]);
        if (!pair_geometry_) return offset;
        const torch::Tensor length = offset.norm(2, 2, true);
        return torch::cat({offset, length, offset / length.clamp_min(kMinPairDistance)}, 2);
      };
      const torch::Tensor pair_colours =
          torch::cat({colours.index_select(1, pair_first_[n]), colours.index_select(1, pair_second_[n])}, 2);
      const torch::Tensor input = torch::cat({geometry(parts[0]), geometry(parts[1]), pair_colours}, 2);
      code.pairs = torch::relu(pair2_->forward(torch::relu(pair1_->forward(input))));
      code.pair_keys = pair_key_ ? code.pairs + pair_key_->forward(pair_colours) : code.pairs;
    }
    // The pair code pools the block codes: the same for any order of the block slots.
    code.pair = torch::tanh(encoder2_->forward(std::get<0>(code.blocks.max(1))));
    return code;
  }
  // The goal decoder's scores [B, candidates]: per ordered pair of blocks (first, second), one per
  // relation of the first to the second, then "near"; then per block one per region; with
  // describe_nothing, last, "nothing was achieved". Each reads its pair's or block's code beside
  // the pooled code of the whole scene (the last one that code alone).
  torch::Tensor GoalLogits(const Code& code) {
    auto head = [&](const torch::Tensor& codes, torch::nn::Linear& first, torch::nn::Linear& second) {
      return second->forward(torch::relu(LinearBesideShared(first, codes, code.pair))).flatten(1);
    };
    std::vector<torch::Tensor> scores = {head(code.pairs, relation_head1_, relation_head2_),
                                         head(code.blocks, region_head1_, region_head2_)};
    if (nothing_head_) scores.push_back(nothing_head_->forward(code.pair));
    return torch::cat(scores, 1);
  }

  // The decoder's state before the first token, [1, B, S]: the GRU's hidden state (the pooled
  // code) and, with input feeding, the attended codes of the step before (zeros at first).
  torch::Tensor InitialState(const Code& code) const {
    if (!cell_) return code.pair.unsqueeze(0);
    return torch::cat({code.pair, torch::zeros({code.pair.size(0), attended_})}, 1).unsqueeze(0);
  }
  // Tokens [B, T] with codes and a state [1, B, S] -> logits [B, T, V], the state after them.
  std::pair<torch::Tensor, torch::Tensor> Decode(const torch::Tensor& tokens, const Code& code,
                                                 const torch::Tensor& state) {
    const torch::Tensor embedded = embedding_->forward(tokens);
    if (!cell_) {
      const torch::Tensor context = code.pair.unsqueeze(1).expand({-1, tokens.size(1), -1});
      auto [outputs, next] = gru_->forward(torch::cat({embedded, context}, 2), state);
      return {output_->forward(torch::cat({outputs, Attend(outputs, code)}, 2)), next};
    }
    // Input feeding: each step reads what the step before attended to, so the block or pair
    // it named a colour from is the one it goes on to name a direction, region and reference
    // from (without it, most wrong relations had the right blocks in the wrong direction).
    torch::Tensor hidden = state[0].narrow(1, 0, hidden_), attended = state[0].narrow(1, hidden_, attended_);
    std::vector<torch::Tensor> logits;
    for (int64_t t = 0; t < tokens.size(1); ++t) {
      hidden = cell_->forward(torch::cat({embedded.select(1, t), code.pair, attended}, 1), hidden);
      attended = Attend(hidden.unsqueeze(1), code).squeeze(1);
      logits.push_back(output_->forward(torch::cat({hidden, attended}, 1)));
    }
    return {torch::stack(logits, 1), torch::cat({hidden, attended}, 1).unsqueeze(0)};
  }

 private:
  // Dot-product attention of decoder outputs [B, T, H] over the block codes, and apart over the
  // pair codes when there are some: [B, T, attended_].
  torch::Tensor Attend(const torch::Tensor& outputs, const Code& code) const {
    auto attend = [&](const torch::Tensor& keys, const torch::Tensor& codes) {
      return torch::bmm(torch::softmax(torch::bmm(outputs, keys.transpose(1, 2)), 2), codes);
    };
    if (!code.pairs.defined()) return attend(code.block_keys, code.blocks);
    return torch::cat({attend(code.block_keys, code.blocks), attend(code.pair_keys, code.pairs)}, 2);
  }

  int hidden_ = 0, attended_ = 0;  // GRU width; width of the attended codes
  bool pair_geometry_ = false;
  torch::nn::Linear encoder2_{nullptr}, block1_{nullptr}, block2_{nullptr}, output_{nullptr};
  torch::nn::Linear pair1_{nullptr}, pair2_{nullptr};
  torch::nn::Linear block_key_{nullptr}, pair_key_{nullptr};  // with colour_keys
  torch::nn::Linear relation_head1_{nullptr}, relation_head2_{nullptr}, region_head1_{nullptr}, region_head2_{nullptr};
  torch::nn::Linear nothing_head_{nullptr};  // describe_nothing
  // Per block count, the block indices of each ordered pair.
  std::array<torch::Tensor, kMaxBlocks + 1> pair_first_, pair_second_;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::GRU gru_{nullptr};       // without input feeding: the whole sequence in one call
  torch::nn::GRUCell cell_{nullptr};  // with it: one step at a time
};
TORCH_MODULE(GeneratorNet);

// The goal decoder's kernel layout for a config, and the network's parameters in its GoalTensor
// order (undefined where absent).
inline GoalLayout GoalLayoutOf(const GeneratorConfig& config) {
  GoalLayout layout;
  layout.hidden = config.hidden;
  layout.pair_geometry = config.pair_geometry;
  layout.describe_nothing = config.describe_nothing;
  layout.position_scale = kPositionScale;
  return layout;
}
inline std::vector<torch::Tensor> GoalParameters(GeneratorNetImpl& net) {
  static const char* const kLayers[kNumGoalTensors / 2] = {"encoder2",     "block1",       "block2",
                                                           "relation_head1", "relation_head2", "region_head1",
                                                           "region_head2", "nothing_head", "pair1", "pair2"};
  const auto named = net.named_parameters();
  std::vector<torch::Tensor> parameters(kNumGoalTensors);
  for (int layer = 0; layer < kNumGoalTensors / 2; ++layer) {
    for (int part = 0; part < 2; ++part) {
      const std::string name = std::string(kLayers[layer]) + (part == 0 ? ".weight" : ".bias");
      if (const torch::Tensor* parameter = named.find(name)) parameters[2 * layer + part] = *parameter;
    }
  }
  return parameters;
}

}  // namespace higher
