#include "base/stats.h"

#include <cmath>

#include <gtest/gtest.h>

namespace higher {
namespace {

TEST(Wilson95, MatchesTheFormulaAtKnownPoints) {
  const Interval none = Wilson95(0, 10);
  EXPECT_DOUBLE_EQ(none.low, 0);
  EXPECT_NEAR(none.high, 0.2775, 1e-4);
  const Interval half = Wilson95(5, 10);
  EXPECT_NEAR(half.low, 0.2366, 1e-4);
  EXPECT_NEAR(half.high, 0.7634, 1e-4);
  const Interval all = Wilson95(100, 100);
  EXPECT_NEAR(all.low, 0.9630, 1e-4);
  EXPECT_DOUBLE_EQ(all.high, 1);
  EXPECT_DOUBLE_EQ(Wilson95(0, 0).high, 0);
}

TEST(MeanInterval95, UsesStudentsTForTheNumberOfValues) {
  // Three seeds: sd 0.1, t(2) = 4.303, half-width 4.303 * 0.1 / sqrt(3).
  const MeanInterval three = MeanInterval95({0.8, 0.9, 1.0});
  EXPECT_NEAR(three.mean, 0.9, 1e-12);
  EXPECT_NEAR(three.half_width, 4.303 * 0.1 / std::sqrt(3.0), 1e-9);
  // Past the table, the expansion stays close to the exact quantile (t(40) = 2.0211).
  std::vector<double> many(41);
  for (size_t i = 0; i < many.size(); ++i) many[i] = i % 2;
  double sd = 0;
  for (double v : many) sd += (v - 20.0 / 41) * (v - 20.0 / 41) / 40;
  sd = std::sqrt(sd);
  EXPECT_NEAR(MeanInterval95(many).half_width, 2.0211 * sd / std::sqrt(41.0), 2e-3 * sd / std::sqrt(41.0));
  // One value has no spread to measure; none has no mean.
  EXPECT_DOUBLE_EQ(MeanInterval95({0.5}).half_width, 0);
  EXPECT_DOUBLE_EQ(MeanInterval95({0.5}).mean, 0.5);
  EXPECT_DOUBLE_EQ(MeanInterval95({}).mean, 0);
}

}  // namespace
}  // namespace higher
