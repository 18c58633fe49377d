// The blocks kernel against the torch network it rewrites: the same Q-values and the same
// gradients, parameter by parameter, on random parameters and inputs.
#include "agent/blocks_kernel.h"

#include <gtest/gtest.h>

#include "agent/q_network.h"
#include "tests/agent/network_inputs.h"

namespace higher {
namespace {

// The network's parameters as one vector, in parameters() order (KernelLayout's offsets).
std::vector<float> FlatParameters(QNetwork& network) {
  std::vector<torch::Tensor> pieces;
  for (const auto& parameter : network->parameters()) pieces.push_back(parameter.detach().reshape(-1));
  const torch::Tensor flat = torch::cat(pieces).contiguous();
  return std::vector<float>(flat.data_ptr<float>(), flat.data_ptr<float>() + flat.numel());
}

// int32 rows of `tokens` [B, width], as a batch holds them.
std::vector<int32_t> Int32(const torch::Tensor& t) {
  const torch::Tensor c = t.to(torch::kInt32).contiguous();
  return std::vector<int32_t>(c.data_ptr<int32_t>(), c.data_ptr<int32_t>() + c.numel());
}

// Random rows as a batch holds them: tokens trimmed to the longest instruction (as the learner
// trims them) for the torch network, and padded to the full token length for the kernel.
struct KernelRows {
  torch::Tensor observations, tokens, lengths;
  std::vector<int32_t> token_rows, length_rows;
  BlocksInput Input() const {
    return {static_cast<int>(observations.size(0)), observations.data_ptr<float>(), token_rows.data(), length_rows.data(),
            kTokens};
  }
};
KernelRows RandomKernelRows(int rows) {
  KernelRows out;
  RandomInputs(rows, &out.observations, &out.tokens, &out.lengths);
  out.tokens = out.tokens.narrow(1, 0, out.lengths.max().item<int64_t>());
  out.token_rows = Int32(torch::constant_pad_nd(out.tokens, {0, kTokens - out.tokens.size(1)}, 0));
  out.length_rows = Int32(out.lengths);
  return out;
}

TEST(BlocksKernel, GivesTheNetworksQValuesAndGradients) {
  for (const auto& [encoder, colour_free] :
       std::vector<std::pair<std::string, bool>>{{"flat", true}, {"flat", false}, {"bag", true}, {"bag", false}}) {
    SCOPED_TRACE(encoder + (colour_free ? ", colour-free code" : ", code reads colours"));
    AgentConfig config;
    config.encoder = encoder;
    config.colour_free_code = colour_free;
    torch::manual_seed(3);
    QNetwork network(config, BlocksShape());
    {
      // Biases and positions away from torch's initial values, so that each one's gradient counts.
      torch::NoGradGuard no_grad;
      for (auto& parameter : network->parameters()) parameter.add_(0.05 * torch::randn(parameter.sizes()));
    }
    BlocksLayout layout;
    ASSERT_TRUE(network->KernelLayout(&layout));
    const std::vector<float> weights = FlatParameters(network);
    ASSERT_EQ(static_cast<int64_t>(weights.size()), layout.size);

    const KernelRows rows = RandomKernelRows(32);
    const BlocksInput input = rows.Input();

    BlocksCode code;
    BlocksHead head;
    BlocksEncode(layout, weights.data(), input, &code);
    BlocksForward(layout, weights.data(), input, code, &head);
    const torch::Tensor q = network->forward(rows.observations, rows.tokens, rows.lengths);
    const torch::Tensor kernel_q = torch::from_blob(head.q.data(), q.sizes()).clone();
    EXPECT_TRUE(torch::allclose(kernel_q, q, 1e-4, 1e-5)) << (kernel_q - q).abs().max().item<float>();

    // Gradients of one random mix of the outputs.
    const torch::Tensor mix = torch::randn(q.sizes()).contiguous();
    network->zero_grad();
    (q * mix).sum().backward();
    std::vector<float> grads(layout.size, 0.0f);
    BlocksScratch scratch;
    BlocksBackward(layout, weights.data(), input, code, head, mix.data_ptr<float>(), &scratch, grads.data());
    int64_t offset = 0;
    for (const auto& item : network->named_parameters()) {
      const torch::Tensor& parameter = item.value();
      const torch::Tensor expected = parameter.grad().defined() ? parameter.grad() : torch::zeros_like(parameter);
      const torch::Tensor kernel = torch::from_blob(grads.data() + offset, parameter.sizes()).clone();
      EXPECT_TRUE(torch::allclose(kernel, expected, 1e-4, 1e-5))
          << item.key() << ": " << (kernel - expected).abs().max().item<float>();
      offset += parameter.numel();
    }
  }
}

// A next state's forward that takes over its state's reads of the instruction gives the Q-values
// of one that computes them; and when a slot's colour differs, it computes them.
TEST(BlocksKernel, TakesTheReadsOfAStateWithTheSameColours) {
  AgentConfig config;
  torch::manual_seed(3);
  QNetwork network(config, BlocksShape());
  BlocksLayout layout;
  ASSERT_TRUE(network->KernelLayout(&layout));
  const std::vector<float> weights = FlatParameters(network);
  const KernelRows rows = RandomKernelRows(16);
  const BlocksInput now = rows.Input();
  BlocksCode code;
  BlocksHead head;
  BlocksEncode(layout, weights.data(), now, &code);
  BlocksForward(layout, weights.data(), now, code, &head);

  // The blocks moved, and the pusher; then also one block of one row recoloured.
  torch::Tensor moved = rows.observations.clone();
  for (int slot = 0; slot < kBlocks; ++slot) moved.narrow(1, slot * kFloatsPerBlock, 2).uniform_(-0.5, 0.5);
  moved.narrow(1, kBlocks * kFloatsPerBlock, 2).uniform_(-0.5, 0.5);
  torch::Tensor recoloured = moved.clone();
  recoloured.narrow(1, kFloatsPerBlock + 2, kNumColors)[5] = recoloured.narrow(1, kFloatsPerBlock + 2, kNumColors)[5].roll(1);
  for (const auto& [name, next_observations] : {std::pair{"moved", moved}, std::pair{"recoloured", recoloured}}) {
    SCOPED_TRACE(name);
    BlocksInput next = now;
    next.observations = next_observations.data_ptr<float>();
    BlocksHead computed, taken;
    BlocksForward(layout, weights.data(), next, code, &computed);
    BlocksForward(layout, weights.data(), next, code, &taken, &head);
    EXPECT_EQ(taken.q, computed.q);
    EXPECT_NE(taken.q, head.q);
  }
}

TEST(BlocksKernel, RefusesATokenOutsideTheVocabulary) {
  AgentConfig config;
  QNetwork network(config, BlocksShape());
  BlocksLayout layout;
  ASSERT_TRUE(network->KernelLayout(&layout));
  const std::vector<float> weights = FlatParameters(network);
  std::vector<float> observations(ObservationSize(kBlocks), 0.0f);
  std::vector<int32_t> tokens(kTokens, 0), lengths = {3};
  tokens[0] = 2;
  tokens[1] = kVocab;  // one past the last id
  tokens[2] = 2;
  BlocksCode code;
  try {
    BlocksEncode(layout, weights.data(), {1, observations.data(), tokens.data(), lengths.data(), kTokens}, &code);
    FAIL() << "expected an error";
  } catch (const std::out_of_range& e) {
    EXPECT_NE(std::string(e.what()).find("token id 16"), std::string::npos) << e.what();
  }
}

TEST(BlocksKernel, CoversOnlyTheShapeItComputes) {
  AgentConfig config;
  BlocksLayout layout;
  EXPECT_TRUE(QNetwork(config, BlocksShape())->KernelLayout(&layout));
  config.encoder = "bag";
  EXPECT_TRUE(QNetwork(config, BlocksShape())->KernelLayout(&layout));
  config.encoder = "gru";
  EXPECT_FALSE(QNetwork(config, BlocksShape())->KernelLayout(&layout));
  config.encoder = "flat";
  config.state_net = "mlp";
  EXPECT_FALSE(QNetwork(config, BlocksShape())->KernelLayout(&layout));
}

}  // namespace
}  // namespace higher
