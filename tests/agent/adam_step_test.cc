#include "agent/adam_step.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "agent/adam_in_one_pass.h"

namespace higher {
namespace {

// Five steps of AdamStep on a parameter follow torch::optim::Adam's on a copy of it, for
// gradients of changing size and sign, scaled or not, in the parameter and in both moments.
TEST(AdamStep, FollowsTorchsAdamStepByStep) {
  torch::manual_seed(2);
  const int64_t n = 1003;  // not a multiple of a vector's width
  torch::Tensor reference = torch::randn({n}, torch::requires_grad());
  std::vector<float> param(reference.data_ptr<float>(), reference.data_ptr<float>() + n);
  std::vector<float> exp_avg(n, 0.0f), exp_avg_sq(n, 0.0f);
  const AdamSettings settings{3e-3, 0.9, 0.999, 1e-8};
  torch::optim::Adam adam({reference}, torch::optim::AdamOptions(settings.learning_rate));
  for (int step = 1; step <= 5; ++step) {
    // Every other step scales the gradient first, as a clip does.
    const torch::Tensor grad = torch::randn({n}) * std::pow(10.0, step - 3);
    const float scale = step % 2 == 0 ? 0.25f : 1.0f;
    reference.mutable_grad() = grad * scale;
    adam.step();
    AdamStep(settings, step, n, grad.data_ptr<float>(), scale, param.data(), exp_avg.data(), exp_avg_sq.data());
    const auto& state = static_cast<const torch::optim::AdamParamState&>(
        *adam.state().at(ParameterKey(reference)));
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

// ClipFactor is clip_grad_norm_'s factor: below 1 for a gradient longer than the limit, 1 else.
TEST(AdamStep, ClipFactorIsClipGradNormsFactor) {
  torch::manual_seed(4);
  for (const double max_norm : {0.5, 10.0, 1e4}) {
    torch::Tensor parameter = torch::zeros({1003}, torch::requires_grad());
    const torch::Tensor grad = torch::randn({1003}) * 3;
    parameter.mutable_grad() = grad.clone();
    torch::nn::utils::clip_grad_norm_(parameter, max_norm);
    const float factor = ClipFactor(grad.data_ptr<float>(), 1003, max_norm);
    const torch::Tensor clipped = grad * factor;
    EXPECT_LE((clipped - parameter.grad()).abs().max().item<double>(), 1e-6 * grad.abs().max().item<double>())
        << "max_norm " << max_norm;
    if (max_norm >= 1e4) EXPECT_EQ(factor, 1.0f);
  }
}

}  // namespace
}  // namespace higher
