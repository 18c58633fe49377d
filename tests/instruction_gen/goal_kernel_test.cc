#include "instruction_gen/goal_kernel.h"

#include <gtest/gtest.h>

#include <random>

#include "envs/goal.h"
#include "instruction_gen/generator_net.h"

namespace higher {
namespace {

// The relative distance of two tensors, against the larger's norm.
double Distance(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).norm().item<double>() / std::max(a.norm().item<double>(), b.norm().item<double>());
}

// `rows` observations of n blocks: positions within +-0.4 m, distinct one-hot colours, a pusher.
std::vector<float> Observations(int rows, int n, std::mt19937& rng) {
  const int size = n * kFloatsPerBlock + 2;
  std::uniform_real_distribution<float> place(-0.4f, 0.4f);
  std::vector<float> out(static_cast<size_t>(rows) * size, 0.0f);
  for (int r = 0; r < rows; ++r) {
    float* row = out.data() + static_cast<size_t>(r) * size;
    std::vector<int> colours = {0, 1, 2, 3, 4};
    std::shuffle(colours.begin(), colours.end(), rng);
    for (int b = 0; b < n; ++b) {
      row[b * kFloatsPerBlock] = place(rng), row[b * kFloatsPerBlock + 1] = place(rng);
      row[b * kFloatsPerBlock + 2 + colours[b]] = 1.0f;
    }
    row[size - 2] = place(rng), row[size - 1] = place(rng);
  }
  return out;
}

// The goal decoder's scores, loss and every parameter's gradient from the kernel against the
// torch network's (GeneratorNetImpl's Encode and GoalLogits, the training loss as a mean over
// the rows with a target), on random parameters and scenes of each block count.
TEST(GoalKernel, GivesTheNetworksScoresLossAndGradients) {
  struct Case {
    int hidden;
    bool pair_geometry, describe_nothing;
  };
  for (const Case& c : {Case{128, true, true}, Case{16, false, true}, Case{16, true, false}}) {
    GeneratorConfig config;
    config.decoder = "goal";
    config.hidden = c.hidden;
    config.pair_geometry = c.pair_geometry;
    config.describe_nothing = c.describe_nothing;
    torch::manual_seed(3);
    GeneratorNet net(config, 12);
    // Biases away from 0, so that the relus' both sides are taken.
    {
      torch::NoGradGuard no_grad;
      for (auto& parameter : net->parameters()) parameter.uniform_(-0.3, 0.3);
    }
    const GoalLayout layout = GoalLayoutOf(config);
    const std::vector<torch::Tensor> parameters = GoalParameters(*net);
    GoalWeights weights{};
    for (int t = 0; t < kNumGoalTensors; ++t) {
      if (parameters[t].defined()) weights[t] = parameters[t].data_ptr<float>();
    }
    std::mt19937 rng(11);
    for (int n : {2, 3, 5}) {
      const int rows = 9, size = n * kFloatsPerBlock + 2, C = layout.candidates(n);
      const std::vector<float> starts = Observations(rows, n, rng), states = Observations(rows, n, rng);
      // Targets: one to three candidates a row, and row 4 none (it trains nothing).
      std::vector<uint8_t> targets(static_cast<size_t>(rows) * C, 0);
      for (int r = 0; r < rows; ++r) {
        if (r == 4) continue;
        for (int k = 0; k <= r % 3; ++k) targets[static_cast<size_t>(r) * C + (r * 7 + k * 5) % C] = 1;
      }
      const float scale = 1.0f / (rows - 1);

      // Torch: the network and autograd.
      const auto tensor = [&](const std::vector<float>& v) {
        return torch::from_blob(const_cast<float*>(v.data()), {rows, size}, torch::kFloat32).clone();
      };
      const torch::Tensor logits = net->GoalLogits(net->Encode(StatePair(tensor(starts), tensor(states))));
      ASSERT_EQ(logits.size(1), C);
      const torch::Tensor mask =
          torch::from_blob(targets.data(), {rows, C}, torch::kUInt8).to(torch::kBool);
      const torch::Tensor trained = mask.any(1);
      const torch::Tensor loss =
          (torch::logsumexp(logits, 1) - torch::logsumexp(logits.masked_fill(mask.logical_not(), -INFINITY), 1))
              .masked_select(trained)
              .sum() * scale;
      std::vector<torch::Tensor> defined;
      for (const torch::Tensor& p : parameters) {
        if (p.defined()) defined.push_back(p);
      }
      const std::vector<torch::Tensor> expected = torch::autograd::grad({loss}, defined);

      // The kernel.
      GoalForward forward;
      GoalScores(layout, weights, starts.data(), states.data(), rows, size, &forward);
      const torch::Tensor got_logits = torch::from_blob(forward.logits.data(), {rows, C}, torch::kFloat32);
      EXPECT_LT(Distance(got_logits, logits), 1e-5) << n << " blocks, hidden " << c.hidden;
      std::vector<float> d_logits;
      const double got_loss = GoalLossGradient(forward, targets.data(), scale, &d_logits) * scale;
      EXPECT_NEAR(got_loss, loss.item<double>(), 1e-5 * std::abs(loss.item<double>()));
      std::vector<std::vector<float>> grads(kNumGoalTensors);
      GoalGradients grad_pointers{};
      for (int t = 0; t < kNumGoalTensors; ++t) {
        if (!parameters[t].defined()) continue;
        grads[t].assign(parameters[t].numel(), 0.0f);
        grad_pointers[t] = grads[t].data();
      }
      GoalScratch scratch;
      GoalBackward(layout, weights, forward, d_logits.data(), &scratch, grad_pointers);
      size_t next = 0;
      for (int t = 0; t < kNumGoalTensors; ++t) {
        if (!parameters[t].defined()) continue;
        const torch::Tensor got = torch::from_blob(grads[t].data(), parameters[t].sizes(), torch::kFloat32);
        EXPECT_LT(Distance(got, expected[next++]), 1e-5) << "tensor " << t << ", " << n << " blocks, hidden " << c.hidden;
      }
    }
  }
}

}  // namespace
}  // namespace higher
