// One Adam step on a parameter's floats in one pass over it, its gradient and its two moments,
// with torch::optim::Adam's arithmetic (no weight decay, no amsgrad): torch makes eight passes,
// each an operation with its own dispatch, which for a small network cost more than the
// arithmetic (docs/performance.md). The caller keeps the moments and the step count, so they
// can be torch's own optimizer state and be saved with it.
#pragma once

#include <cstddef>
#include <cstdint>

namespace higher {

struct AdamSettings {
  double learning_rate = 1e-3, beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
};

// `step`: this step's number, counting from 1. With g the gradient times grad_scale (a clip's
// factor, or 1) and m and v the moments:
//   m = beta1 m + (1 - beta1) g,  v = beta2 v + (1 - beta2) g^2,
//   p -= (lr / (1 - beta1^step)) m / (sqrt(v) / sqrt(1 - beta2^step) + eps).
void AdamStep(const AdamSettings& settings, int64_t step, size_t n, const float* grad, float grad_scale, float* param,
              float* exp_avg, float* exp_avg_sq);

// The factor torch::nn::utils::clip_grad_norm_ scales a gradient by: max_norm over its 2-norm
// (plus 1e-6), at most 1.
float ClipFactor(const float* grad, size_t n, double max_norm);

}  // namespace higher
