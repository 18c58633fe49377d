// 95% intervals for the figures the project reports: a success rate out of trials (Wilson),
// and a mean over seeds (Student's t).
#pragma once

#include <vector>

namespace higher {

struct Interval {
  double low = 0;
  double high = 0;
};

// Wilson score interval at 95% for successes out of trials ({0, 0} without trials).
Interval Wilson95(int successes, int trials);

// The mean of some values (one per seed) and the half-width of its 95% interval by Student's t;
// the half-width is 0 for fewer than two values, which give no spread to measure.
struct MeanInterval {
  double mean = 0;
  double half_width = 0;
};
MeanInterval MeanInterval95(const std::vector<double>& values);

}  // namespace higher
