#include "instruction_gen/linear_beside_shared.h"

#include <gtest/gtest.h>

namespace higher {
namespace {

// The relative distance of two tensors, against the larger's norm.
double Distance(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).norm().item<double>() / std::max(a.norm().item<double>(), b.norm().item<double>());
}

TEST(LinearBesideShared, GivesTheConcatenatedLayersValuesAndGradients) {
  torch::manual_seed(5);
  for (const auto& [rows, items, width] : {std::tuple{64, 6, 128}, {3, 1, 7}, {5, 20, 16}}) {
    torch::nn::Linear layer(2 * width, width);
    const torch::Tensor item_codes = torch::randn({rows, items, width}, torch::requires_grad());
    const torch::Tensor shared = torch::randn({rows, width}, torch::requires_grad());
    const torch::Tensor upstream = torch::randn({rows, items, width});

    // The concatenated form: the shared code repeated beside every item.
    const torch::Tensor repeated = shared.unsqueeze(1).expand({-1, items, -1});
    const torch::Tensor expected = layer->forward(torch::cat({item_codes, repeated}, 2));
    const std::vector<torch::Tensor> inputs = {item_codes, shared, layer->weight, layer->bias};
    const std::vector<torch::Tensor> expected_grads = torch::autograd::grad({expected}, inputs, {upstream});

    const torch::Tensor got = LinearBesideShared(layer, item_codes, shared);
    ASSERT_EQ(got.sizes(), expected.sizes());
    EXPECT_LT(Distance(got, expected), 1e-6) << rows << " rows of " << items;
    const std::vector<torch::Tensor> got_grads = torch::autograd::grad({got}, inputs, {upstream});
    for (size_t i = 0; i < inputs.size(); ++i) {
      EXPECT_LT(Distance(got_grads[i], expected_grads[i]), 1e-6) << "gradient " << i << ", " << rows << " rows";
    }
  }
}

}  // namespace
}  // namespace higher
