#include "base/stats.h"

#include <algorithm>
#include <cmath>

namespace higher {
namespace {

constexpr double kZ975 = 1.959963984540054;  // the normal's 0.975 quantile

// Student's t 0.975 quantile for `dof` degrees of freedom: a table to 30, then the
// Cornish-Fisher expansion about the normal (within 0.001 of the exact value there).
double T975(int dof) {
  static const double kTable[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                                  2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                                  2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  if (dof <= 30) return kTable[dof - 1];
  const double z = kZ975, nu = dof;
  return z + (z * z * z + z) / (4 * nu) + (5 * std::pow(z, 5) + 16 * z * z * z + 3 * z) / (96 * nu * nu);
}

}  // namespace

Interval Wilson95(int successes, int trials) {
  if (trials <= 0) return {};
  const double z = kZ975, n = trials, p = successes / n;
  const double centre = (p + z * z / (2 * n)) / (1 + z * z / n);
  const double half = z * std::sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n);
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

MeanInterval MeanInterval95(const std::vector<double>& values) {
  if (values.empty()) return {};
  const double n = static_cast<double>(values.size());
  double mean = 0;
  for (double v : values) mean += v / n;
  if (values.size() < 2) return {mean, 0};
  double variance = 0;
  for (double v : values) variance += (v - mean) * (v - mean) / (n - 1);
  return {mean, T975(static_cast<int>(values.size()) - 1) * std::sqrt(variance / n)};
}

}  // namespace higher
