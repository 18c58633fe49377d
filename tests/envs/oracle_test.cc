#include "envs/oracle.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "envs/language.h"

namespace higher {
namespace {

// Red at `red`, blue at the origin, green out of the way.
WorldState Scene(Eigen::Vector2d red) {
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kRed, Color::kBlue, Color::kGreen};
  state.positions[0] = red;
  state.positions[1] = {0, 0};
  state.positions[2] = {0.3, 0.3};
  return state;
}

// A point at `distance` from the origin whose direction has cosine `cosine` to −x.
Eigen::Vector2d LeftAt(double distance, double cosine) {
  return distance * Eigen::Vector2d(-cosine, std::sqrt(1 - cosine * cosine));
}

constexpr double kEps = 1e-4;
const Goal kRedLeftOfBlue = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);

TEST(Oracle, RelationDistanceThreshold) {
  const EnvConfig config;
  const Oracle oracle(config);
  EXPECT_TRUE(oracle.Satisfied(kRedLeftOfBlue, Scene(LeftAt(config.relation_distance - kEps, 1))));
  EXPECT_FALSE(oracle.Satisfied(kRedLeftOfBlue, Scene(LeftAt(config.relation_distance + kEps, 1))));
}

TEST(Oracle, RelationConeThreshold) {
  const EnvConfig config;
  const Oracle oracle(config);
  EXPECT_TRUE(oracle.Satisfied(kRedLeftOfBlue, Scene(LeftAt(0.08, config.relation_cos + kEps))));
  EXPECT_FALSE(oracle.Satisfied(kRedLeftOfBlue, Scene(LeftAt(0.08, config.relation_cos - kEps))));
}

TEST(Oracle, EachRelationPointsItsOwnWay) {
  const Oracle oracle{EnvConfig{}};
  const struct { Relation relation; Eigen::Vector2d red; } cases[] = {
      {Relation::kLeftOf, {-0.08, 0}}, {Relation::kRightOf, {0.08, 0}},
      {Relation::kInFrontOf, {0, -0.08}}, {Relation::kBehind, {0, 0.08}}};
  for (const auto& c : cases) {
    for (int r = 0; r < kNumRelations; ++r) {
      const Goal goal = Goal::MakeRelation(Color::kRed, static_cast<Relation>(r), Color::kBlue);
      EXPECT_EQ(oracle.Satisfied(goal, Scene(c.red)), static_cast<Relation>(r) == c.relation)
          << RelationName(static_cast<Relation>(r)) << " with red at " << c.red.transpose();
    }
  }
}

TEST(Oracle, NearThresholdIsSymmetric) {
  const EnvConfig config;
  const Oracle oracle(config);
  const Goal red_near_blue = Goal::MakeNear(Color::kRed, Color::kBlue);
  const Goal blue_near_red = Goal::MakeNear(Color::kBlue, Color::kRed);
  const WorldState inside = Scene({0, config.near_distance - kEps});
  const WorldState outside = Scene({0, config.near_distance + kEps});
  EXPECT_TRUE(oracle.Satisfied(red_near_blue, inside));
  EXPECT_TRUE(oracle.Satisfied(blue_near_red, inside));
  EXPECT_FALSE(oracle.Satisfied(red_near_blue, outside));
}

TEST(Oracle, RegionBoundariesAtThirdsOfTheTable) {
  const EnvConfig config;
  const Oracle oracle(config);
  const double third = config.table_size / 6;  // boundary between centre and sides
  EXPECT_EQ(oracle.RegionOf({0, 0}), Region::kCentre);
  EXPECT_EQ(oracle.RegionOf({-third + kEps, 0}), Region::kCentre);
  EXPECT_EQ(oracle.RegionOf({-third - kEps, 0}), Region::kLeftSide);
  EXPECT_EQ(oracle.RegionOf({third + kEps, 0}), Region::kRightSide);
  EXPECT_EQ(oracle.RegionOf({0, -third - kEps}), Region::kFront);
  EXPECT_EQ(oracle.RegionOf({0, third + kEps}), Region::kBack);
  EXPECT_EQ(oracle.RegionOf({-0.3, -0.3}), Region::kFrontLeftCorner);
  EXPECT_EQ(oracle.RegionOf({0.3, -0.3}), Region::kFrontRightCorner);
  EXPECT_EQ(oracle.RegionOf({-0.3, 0.3}), Region::kBackLeftCorner);
  EXPECT_EQ(oracle.RegionOf({0.3, 0.3}), Region::kBackRightCorner);
  const Goal red_left = Goal::MakeRegion(Color::kRed, Region::kLeftSide);
  EXPECT_TRUE(oracle.Satisfied(red_left, Scene({-third - kEps, 0})));
  EXPECT_FALSE(oracle.Satisfied(red_left, Scene({-third + kEps, 0})));
}

TEST(Oracle, ThresholdsComeFromTheConfig) {
  EnvConfig config;
  config.near_distance = 0.2;
  const Goal red_near_blue = Goal::MakeNear(Color::kRed, Color::kBlue);
  EXPECT_TRUE(Oracle(config).Satisfied(red_near_blue, Scene({0.15, 0})));
  EXPECT_FALSE(Oracle(EnvConfig{}).Satisfied(red_near_blue, Scene({0.15, 0})));
}

TEST(Oracle, AbsentBlocksAreNeverSatisfied) {
  const Oracle oracle{EnvConfig{}};
  EXPECT_FALSE(oracle.Satisfied(Goal::MakeRegion(Color::kPurple, Region::kCentre), Scene({0, 0})));
  EXPECT_FALSE(oracle.Satisfied(Goal::MakeNear(Color::kRed, Color::kYellow), Scene({0, 0})));
}

TEST(Oracle, EnumerateListsExactlyTheTrueGoals) {
  const Oracle oracle{EnvConfig{}};
  const WorldState state = Scene({-0.08, 0});
  const std::vector<Goal> truths = oracle.Enumerate(state);
  for (const Goal& goal : oracle.Candidates(state)) {
    const bool listed = std::find(truths.begin(), truths.end(), goal) != truths.end();
    EXPECT_EQ(listed, oracle.Satisfied(goal, state)) << GoalKey(goal);
  }
  // Every block is in exactly one region.
  int regions = 0;
  for (const Goal& goal : truths) regions += goal.kind == GoalKind::kRegion ? 1 : 0;
  EXPECT_EQ(regions, 3);
  EXPECT_NE(std::find(truths.begin(), truths.end(), kRedLeftOfBlue), truths.end());
}

TEST(Oracle, AchievedIsTrueAtTheEndAndFalseAtTheStart) {
  const Oracle oracle{EnvConfig{}};
  const WorldState start = Scene({-0.3, 0});  // red far left, in the left side
  const WorldState end = Scene({-0.08, 0});   // red just left of blue, in the centre
  const std::vector<Goal> achieved = oracle.Achieved(start, end);
  auto has = [&](const Goal& goal) {
    return std::find(achieved.begin(), achieved.end(), goal) != achieved.end();
  };
  EXPECT_TRUE(has(kRedLeftOfBlue));
  EXPECT_TRUE(has(Goal::MakeRegion(Color::kRed, Region::kCentre)));
  EXPECT_TRUE(has(Goal::MakeNear(Color::kRed, Color::kBlue)));
  EXPECT_FALSE(has(Goal::MakeRegion(Color::kBlue, Region::kCentre)));  // true at the start too
  for (const Goal& goal : achieved) {
    EXPECT_TRUE(oracle.Satisfied(goal, end));
    EXPECT_FALSE(oracle.Satisfied(goal, start));
  }
}

// The oracle's verdict on learned descriptions: a goal achieved between two observations, text
// the grammar does not parse, and the empty text, "nothing was achieved".
TEST(Oracle, JudgesDescriptionsIncludingNothingAchieved) {
  const Oracle oracle{EnvConfig{}};
  const WorldState start = Scene({-0.3, 0}), end = Scene({-0.08, 0});
  std::vector<float> from(ObservationSize(start.num_blocks)), to(from.size());
  EncodeObservation(start, from.data());
  EncodeObservation(end, to.data());
  const int n = start.num_blocks;
  DescriptionVerdict verdict = JudgeDescription(oracle, Describe(kRedLeftOfBlue), from.data(), to.data(), n);
  EXPECT_EQ(verdict.kind, static_cast<int>(GoalKind::kRelation));
  EXPECT_TRUE(verdict.achieved);
  EXPECT_FALSE(JudgeDescription(oracle, Describe(kRedLeftOfBlue), to.data(), to.data(), n).achieved) << "held at the start";
  EXPECT_EQ(JudgeDescription(oracle, "push the red blok", from.data(), to.data(), n).kind, kVerdictUnparsed);
  verdict = JudgeDescription(oracle, "", from.data(), to.data(), n);
  EXPECT_EQ(verdict.kind, kVerdictNothing);
  EXPECT_FALSE(verdict.achieved) << "red reached the centre";
  EXPECT_TRUE(JudgeDescription(oracle, "", to.data(), to.data(), n).achieved);
  EXPECT_STREQ(VerdictKindName(kVerdictNothing), "nothing");
  EXPECT_STREQ(VerdictKindName(kVerdictUnparsed), "unparsed");
}

TEST(TaskSampler, DrawsGoalsFalseAtResetFromItsSplitAndKinds) {
  const EnvConfig config;
  const Oracle oracle(config);
  const WorldState state = Scene({-0.08, 0});
  for (GoalSplit split : {GoalSplit::kTrain, GoalSplit::kHeldout}) {
    TaskSampler sampler(config, split);
    std::mt19937_64 rng(1);
    int kinds[kNumGoalKinds] = {};
    for (int i = 0; i < 300; ++i) {
      const std::optional<Goal> goal = sampler.Sample(state, rng);
      ASSERT_TRUE(goal.has_value());
      EXPECT_FALSE(oracle.Satisfied(*goal, state));
      EXPECT_EQ(SplitOf(*goal), split);
      ++kinds[static_cast<int>(goal->kind)];
    }
    for (int kind = 0; kind < kNumGoalKinds; ++kind) EXPECT_GT(kinds[kind], 50) << kind;
  }
  TaskSampler only_near(config, GoalSplit::kTrain);
  only_near.SetOnlyKind(GoalKind::kNear);
  std::mt19937_64 rng(2);
  for (int i = 0; i < 50; ++i) EXPECT_EQ(only_near.Sample(state, rng)->kind, GoalKind::kNear);
}

}  // namespace
}  // namespace higher
