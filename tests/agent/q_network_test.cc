// The Q-network's blocks that were rewritten for speed (issue #16), against their first, plainer
// formulation: the same Q-values and the same gradients on random inputs.
#include "agent/q_network.h"

#include <gtest/gtest.h>

#include "envs/goal.h"
#include "tests/agent/network_inputs.h"

namespace higher {
namespace {

namespace F = torch::nn::functional;

// The network as first written: tokens padded to the full length before the flat layer,
// attention through batched matmuls, messages averaged through a mask over pairs, and layer1
// over the whole concatenation with the instruction code repeated per slot.
torch::Tensor FirstFormulation(QNetwork& network, const AgentConfig& config, const torch::Tensor& observations,
                               const torch::Tensor& tokens) {
  auto parameters = network->named_parameters();
  auto buffers = network->named_buffers();
  auto linear = [&](const std::string& name, const torch::Tensor& x) {
    const auto* bias = parameters.find(name + ".bias");
    return F::linear(x, parameters[name + ".weight"], bias != nullptr ? *bias : torch::Tensor());
  };
  auto film = [&](const torch::Tensor& features, const torch::Tensor& film_parameters) {
    const auto halves = film_parameters.chunk(2, -1);
    return torch::relu(features * (1 + halves[0]) + halves[1]);
  };
  const auto embed = [&](const torch::Tensor& ids) {
    return F::embedding(ids, parameters["embedding.weight"], F::EmbeddingFuncOptions().padding_idx(0));
  };

  // Encoder
  const torch::Tensor embedded = embed(tokens);
  torch::Tensor coded = embedded;
  if (config.colour_free_code) coded = embed(buffers["code_token_map"].index_select(0, tokens.flatten()).view_as(tokens));
  const torch::Tensor padded = torch::constant_pad_nd(coded, {0, 0, 0, kTokens - tokens.size(1)}, 0);
  const torch::Tensor codes = torch::relu(linear("flat", padded.flatten(1)));

  // Head
  const int64_t batch = observations.size(0), n = kBlocks;
  const torch::Tensor x = observations * buffers["observation_scale"];
  const torch::Tensor slots = x.narrow(1, 0, n * kFloatsPerBlock).view({batch, n, kFloatsPerBlock});
  const torch::Tensor positions = slots.narrow(2, 0, 2);
  const torch::Tensor colours = slots.narrow(2, 2, kNumColors);
  const torch::Tensor pusher = x.narrow(1, n * kFloatsPerBlock, 2).unsqueeze(1);
  torch::Tensor own = torch::cat({slots, pusher - positions}, 2);
  torch::Tensor sender_input = slots;
  if (config.slot_attention) {
    const torch::Tensor placed = embedded + parameters["token_positions"].narrow(0, 0, tokens.size(1)).unsqueeze(0);
    const torch::Tensor keys = linear("key", placed), values = linear("value_token", placed);
    const torch::Tensor queries = linear("query", colours);
    torch::Tensor scores = torch::matmul(queries, keys.transpose(1, 2)) / std::sqrt(static_cast<double>(keys.size(2)));
    scores = scores.masked_fill(tokens.eq(0).unsqueeze(1), -1e9);
    const torch::Tensor context = torch::matmul(torch::softmax(scores, 2), values);
    own = torch::cat({own, context}, 2);
    sender_input = torch::cat({slots, context}, 2);
  }
  const torch::Tensor film_codes = codes.unsqueeze(1);
  torch::Tensor messages = film(linear("pair_receiver", own).unsqueeze(2) + linear("pair_sender", sender_input).unsqueeze(1),
                                linear("film_pair", film_codes).unsqueeze(1));
  const torch::Tensor others = (1 - torch::eye(n)).view({1, n, n, 1});
  messages = (messages * others).sum(2) / static_cast<double>(n - 1);
  torch::Tensor h = torch::cat({own, messages, film_codes.expand({batch, n, codes.size(1)})}, 2);
  h = film(linear("layer1", h), linear("film1", film_codes));
  h = film(linear("layer2", h), linear("film2", film_codes));
  const torch::Tensor advantage = linear("advantage", h).flatten(1);
  const torch::Tensor value = linear("value", std::get<0>(h.max(1)));
  return value + advantage - advantage.mean(-1, true);
}

TEST(QNetwork, RewrittenBlocksGiveTheFirstFormulationsValuesAndGradients) {
  for (const bool slot_attention : {true, false}) {
    SCOPED_TRACE(slot_attention ? "slot attention, colour-free code" : "no attention");
    AgentConfig config;
    config.encoder = "flat";  // the first formulation's encoder
    config.slot_attention = slot_attention;
    config.colour_free_code = slot_attention;
    QNetwork network(config, BlocksShape());
    torch::Tensor observations, tokens, lengths;
    RandomInputs(32, &observations, &tokens, &lengths);

    const torch::Tensor q = network->forward(observations, tokens, lengths);
    const torch::Tensor reference = FirstFormulation(network, config, observations, tokens);
    ASSERT_EQ(q.sizes(), reference.sizes());
    EXPECT_TRUE(torch::allclose(q, reference, 1e-4, 1e-5)) << (q - reference).abs().max().item<float>();

    // Gradients of one random mix of the outputs, parameter by parameter.
    const torch::Tensor mix = torch::randn(q.sizes());
    auto gradients = [&](const torch::Tensor& output) {
      network->zero_grad();
      (output * mix).sum().backward();
      std::vector<torch::Tensor> out;
      for (const auto& parameter : network->parameters()) {
        out.push_back(parameter.grad().defined() ? parameter.grad().clone() : torch::zeros_like(parameter));
      }
      return out;
    };
    const std::vector<torch::Tensor> rewritten = gradients(q), first = gradients(reference);
    const auto names = network->named_parameters().keys();
    for (size_t i = 0; i < first.size(); ++i) {
      EXPECT_TRUE(torch::allclose(rewritten[i], first[i], 1e-4, 1e-5))
          << names[i] << ": " << (rewritten[i] - first[i]).abs().max().item<float>();
    }
  }
}

// The fronted order says the same phrases the other way round: "left of the blue block, push
// the red block". With the bag encoder the code is the same and each colour word's key (what
// tells a slot whether it is the subject or the reference) is the same; the flat encoder reads
// positions, so both change.
TEST(QNetwork, BagEncoderReadsTheFrontedOrderAsTheTrainingOrder) {
  constexpr int64_t kBos = 2, kVerb = 8, kThe = 9, kRed = 3, kNoun = 10, kLeftOf = 11, kBlue = 5, kEos = 12;
  const torch::Tensor tokens = torch::tensor({{kBos, kVerb, kThe, kRed, kNoun, kLeftOf, kThe, kBlue, kNoun, kEos},
                                              {kBos, kLeftOf, kThe, kBlue, kNoun, kVerb, kThe, kRed, kNoun, kEos}});
  const torch::Tensor lengths = torch::tensor({10, 10});
  const int64_t red_at[2] = {3, 7}, blue_at[2] = {7, 3};
  for (const std::string encoder : {"bag", "flat"}) {
    SCOPED_TRACE(encoder);
    AgentConfig config;
    config.encoder = encoder;
    torch::manual_seed(5);
    QNetwork network(config, BlocksShape());
    torch::NoGradGuard no_grad;
    const InstructionCode code = network->EncodeInstruction(tokens, lengths);
    const bool same_code = torch::allclose(code.code[0], code.code[1], 1e-5, 1e-6);
    const bool same_keys = torch::allclose(code.keys[0][red_at[0]], code.keys[1][red_at[1]], 1e-5, 1e-6) &&
                           torch::allclose(code.keys[0][blue_at[0]], code.keys[1][blue_at[1]], 1e-5, 1e-6);
    EXPECT_EQ(same_code, encoder == "bag");
    EXPECT_EQ(same_keys, encoder == "bag");
  }
}

}  // namespace
}  // namespace higher
