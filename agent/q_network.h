// The language-conditioned Q-network (torch): token embeddings and an encoder (flat or GRU)
// encode the instruction, an MLP encodes the state (with the instruction code beside it), FiLM
// (as in BabyAI) lets the instruction scale and shift each state layer, and a dueling head
// gives one Q-value per discrete push.
#pragma once

#include <torch/torch.h>

#include "agent/config.h"

namespace higher {

struct QNetworkShape {
  int observation_size;
  int num_actions;
  int vocab_size;
  int token_length;  // ids per instruction, padded (the flat encoder reads all of them)
};

class QNetworkImpl : public torch::nn::Module {
 public:
  QNetworkImpl(const AgentConfig& config, const QNetworkShape& shape);

  // tokens [B, L] (padded with 0), lengths [B] -> instruction codes [B, gru_hidden].
  torch::Tensor EncodeInstruction(const torch::Tensor& tokens, const torch::Tensor& lengths);
  // observations [B, D], codes [B, gru_hidden] -> Q [B, A].
  torch::Tensor Head(const torch::Tensor& observations, const torch::Tensor& codes);
  torch::Tensor forward(const torch::Tensor& observations, const torch::Tensor& tokens,
                        const torch::Tensor& lengths) {
    return Head(observations, EncodeInstruction(tokens, lengths));
  }

 private:
  bool dueling_;
  bool film_;
  bool flat_;
  int token_length_;
  torch::Tensor observation_scale_;  // [D], see AgentConfig::position_scale
  torch::nn::Linear flat_layer_{nullptr};
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::GRU gru_{nullptr};
  torch::nn::Linear layer1_{nullptr}, layer2_{nullptr};
  torch::nn::Linear film1_{nullptr}, film2_{nullptr};  // each gives (gamma, beta) for a layer
  torch::nn::Linear value_{nullptr}, advantage_{nullptr};
};
TORCH_MODULE(QNetwork);

}  // namespace higher
