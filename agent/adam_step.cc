#include "agent/adam_step.h"

#include <algorithm>
#include <cmath>

#include "agent/kernel_parts.h"

namespace higher {

HIGHER_KERNEL_ENTRY void AdamStep(const AdamSettings& s, int64_t step, size_t n, const float* __restrict grad,
                                  float grad_scale, float* __restrict param, float* __restrict exp_avg,
                                  float* __restrict exp_avg_sq) {
  // The scalars in double, as torch computes them, then used as floats, as its kernels do.
  const double correction1 = 1 - std::pow(s.beta1, static_cast<double>(step));
  const double correction2 = 1 - std::pow(s.beta2, static_cast<double>(step));
  const float beta1 = static_cast<float>(s.beta1), beta2 = static_cast<float>(s.beta2);
  const float rest1 = static_cast<float>(1 - s.beta1), rest2 = static_cast<float>(1 - s.beta2);
  const float root2 = static_cast<float>(std::sqrt(correction2)), eps = static_cast<float>(s.eps);
  const float step_size = static_cast<float>(s.learning_rate / correction1);
  for (size_t i = 0; i < n; ++i) {
    const float g = grad[i] * grad_scale;
    const float m = exp_avg[i] * beta1 + rest1 * g;
    const float v = exp_avg_sq[i] * beta2 + rest2 * g * g;
    exp_avg[i] = m, exp_avg_sq[i] = v;
    param[i] -= step_size * (m / (std::sqrt(v) / root2 + eps));
  }
}

HIGHER_KERNEL_ENTRY float ClipFactor(const float* __restrict grad, size_t n, double max_norm) {
  // The squares summed in 16 lanes (so that the loop vectorizes), then the lanes in double.
  constexpr size_t kLanes = 16;
  float lanes[kLanes] = {};
  size_t i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (size_t j = 0; j < kLanes; ++j) lanes[j] += grad[i + j] * grad[i + j];
  }
  double total = 0;
  for (const float lane : lanes) total += lane;
  for (; i < n; ++i) total += static_cast<double>(grad[i]) * grad[i];
  return static_cast<float>(std::min(1.0, max_norm / (std::sqrt(total) + 1e-6)));
}

}  // namespace higher
