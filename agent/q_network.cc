#include "agent/q_network.h"

#include "envs/goal.h"

namespace higher {

QNetworkImpl::QNetworkImpl(const AgentConfig& config, const QNetworkShape& shape)
    : dueling_(config.dueling), film_(config.film), flat_(config.encoder == "flat"), token_length_(shape.token_length) {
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
  layer1_ = register_module("layer1", torch::nn::Linear(shape.observation_size + config.gru_hidden, config.hidden));
  layer2_ = register_module("layer2", torch::nn::Linear(config.hidden, config.hidden));
  film1_ = register_module("film1", torch::nn::Linear(config.gru_hidden, 2 * config.hidden));
  film2_ = register_module("film2", torch::nn::Linear(config.gru_hidden, 2 * config.hidden));
  value_ = register_module("value", torch::nn::Linear(config.hidden, 1));
  advantage_ = register_module("advantage", torch::nn::Linear(config.hidden, shape.num_actions));
}

torch::Tensor QNetworkImpl::EncodeInstruction(const torch::Tensor& tokens, const torch::Tensor& lengths) {
  if (flat_) {
    // Every position's embedding, padded to the full length, through one layer.
    const torch::Tensor padded = torch::constant_pad_nd(tokens, {0, token_length_ - tokens.size(1)}, 0);
    return torch::relu(flat_layer_->forward(embedding_->forward(padded).flatten(1)));
  }
  // The GRU output at each instruction's last real token (padding after it is ignored).
  const torch::Tensor outputs = std::get<0>(gru_->forward(embedding_->forward(tokens)));
  const torch::Tensor last = (lengths - 1).clamp_min(0).view({-1, 1, 1}).expand({-1, 1, outputs.size(2)});
  return outputs.gather(1, last).squeeze(1);
}

torch::Tensor QNetworkImpl::Head(const torch::Tensor& observations, const torch::Tensor& codes) {
  // FiLM: each state layer is scaled (1 + gamma) and shifted (beta) by the instruction.
  auto film = [&](const torch::Tensor& features, const torch::Tensor& parameters) {
    if (!film_) return torch::relu(features);
    const auto halves = parameters.chunk(2, 1);
    return torch::relu(features * (1 + halves[0]) + halves[1]);
  };
  torch::Tensor x = film(layer1_->forward(torch::cat({observations * observation_scale_, codes}, 1)), film1_->forward(codes));
  x = film(layer2_->forward(x), film2_->forward(codes));
  const torch::Tensor advantage = advantage_->forward(x);
  if (!dueling_) return advantage;
  return value_->forward(x) + advantage - advantage.mean(1, true);
}

}  // namespace higher
