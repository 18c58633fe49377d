#include "agent/adam_step.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace higher {
namespace {

// Five steps of AdamStep on a parameter follow torch::optim::Adam's on a copy of it, for
// gradients of changing size and sign, in the parameter and in both moments.
TEST(AdamStep, FollowsTorchsAdamStepByStep) {
  torch::manual_seed(2);
  const int64_t n = 1003;  // not a multiple of a vector's width
  torch::Tensor reference = torch::randn({n}, torch::requires_grad());
  std::vector<float> param(reference.data_ptr<float>(), reference.data_ptr<float>() + n);
  std::vector<float> exp_avg(n, 0.0f), exp_avg_sq(n, 0.0f);
  const AdamSettings settings{3e-3, 0.9, 0.999, 1e-8};
  torch::optim::Adam adam({reference}, torch::optim::AdamOptions(settings.learning_rate));
  for (int step = 1; step <= 5; ++step) {
    const torch::Tensor grad = torch::randn({n}) * std::pow(10.0, step - 3);
    reference.mutable_grad() = grad.clone();
    adam.step();
    AdamStep(settings, step, n, grad.data_ptr<float>(), param.data(), exp_avg.data(), exp_avg_sq.data());
    const auto& state = static_cast<const torch::optim::AdamParamState&>(
        *adam.state().at(c10::guts::to_string(reference.unsafeGetTensorImpl())));
    const auto expect_near = [&](const std::vector<float>& got, const torch::Tensor& expected, const char* what) {
      const torch::Tensor got_tensor = torch::from_blob(const_cast<float*>(got.data()), {n}, torch::kFloat32);
      const double distance = (got_tensor - expected).abs().max().item<double>();
      EXPECT_LE(distance, 1e-6 * std::max(1.0, expected.abs().max().item<double>())) << what << ", step " << step;
    };
    expect_near(param, reference.detach(), "parameter");
    expect_near(exp_avg, state.exp_avg(), "first moment");
    expect_near(exp_avg_sq, state.exp_avg_sq(), "second moment");
  }
}

}  // namespace
}  // namespace higher
