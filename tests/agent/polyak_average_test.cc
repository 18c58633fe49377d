#include "agent/polyak_average.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace higher {
namespace {

// PolyakAverage is the learner's former torch average, target.mul_(1 - tau).add_(online, tau),
// step after step, on a length that is not a multiple of a vector's width.
TEST(PolyakAverage, FollowsTorchsMulAndAdd) {
  torch::manual_seed(5);
  const int64_t n = 1003;
  torch::Tensor reference = torch::randn({n});
  std::vector<float> target(reference.data_ptr<float>(), reference.data_ptr<float>() + n);
  for (const double tau : {0.005, 0.5, 1.0}) {
    for (int step = 0; step < 3; ++step) {
      const torch::Tensor online = torch::randn({n}) * 4;
      reference.mul_(1 - tau).add_(online, tau);
      PolyakAverage(n, online.data_ptr<float>(), tau, target.data());
      const torch::Tensor got = torch::from_blob(target.data(), {n}, torch::kFloat32);
      EXPECT_LE((got - reference).abs().max().item<double>(), 1e-6 * reference.abs().max().item<double>())
          << "tau " << tau << ", step " << step;
    }
  }
}

}  // namespace
}  // namespace higher
