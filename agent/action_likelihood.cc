#include "agent/action_likelihood.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace higher {

double AddActionLikelihoodTerm(const float* q, int rows, int num_actions, const int64_t* actions,
                               const float* weights, double scale, float* d_q) {
  double total = 0;
  for (int b = 0; b < rows; ++b) {
    const double weight = weights == nullptr ? 1.0 : weights[b];
    if (weight <= 0) continue;
    const int64_t action = actions[b];
    if (action < 0 || action >= num_actions) {
      throw std::out_of_range("batch row " + std::to_string(b) + ": action " + std::to_string(action) +
                              " is outside 0.." + std::to_string(num_actions - 1));
    }
    // A stable log-sum-exp: shifted by the row's largest value.
    const float* row = q + static_cast<size_t>(b) * num_actions;
    const double top = *std::max_element(row, row + num_actions);
    double sum = 0;
    for (int a = 0; a < num_actions; ++a) sum += std::exp(row[a] - top);
    total += weight * (top + std::log(sum) - row[action]);
    float* d_row = d_q + static_cast<size_t>(b) * num_actions;
    for (int a = 0; a < num_actions; ++a) {
      d_row[a] += static_cast<float>(scale * weight * std::exp(row[a] - top) / sum);
    }
    d_row[action] -= static_cast<float>(scale * weight);
  }
  return total;
}

}  // namespace higher
