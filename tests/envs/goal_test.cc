#include "envs/goal.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <set>

#include "envs/config.h"
#include "envs/oracle.h"

namespace higher {
namespace {

TEST(GoalSplit, HoldsOutAFifthOfEachKind) {
  int total[kNumGoalKinds] = {}, heldout[kNumGoalKinds] = {};
  for (const Goal& goal : AllGoals()) {
    ++total[static_cast<int>(goal.kind)];
    if (SplitOf(goal) == GoalSplit::kHeldout) ++heldout[static_cast<int>(goal.kind)];
  }
  EXPECT_EQ(total[0], 80);
  EXPECT_EQ(heldout[0], 16);
  EXPECT_EQ(total[1], 45);
  EXPECT_EQ(heldout[1], 9);
  EXPECT_EQ(total[2], 20);
  EXPECT_EQ(heldout[2], 4);
}

TEST(GoalSplit, EveryWordStillAppearsInTraining) {
  // Each colour as subject and as reference of each relation, and in each region.
  std::set<std::string> seen;
  for (const Goal& goal : AllGoals()) {
    if (SplitOf(goal) != GoalSplit::kTrain) continue;
    if (goal.kind == GoalKind::kRelation) {
      seen.insert(std::string("subject ") + ColorName(goal.subject) + " " + RelationName(goal.relation));
      seen.insert(std::string("reference ") + ColorName(goal.reference) + " " + RelationName(goal.relation));
    } else if (goal.kind == GoalKind::kRegion) {
      seen.insert(std::string("region ") + RegionName(goal.region));
      seen.insert(std::string("in a region ") + ColorName(goal.subject));
    } else {
      seen.insert(std::string("near ") + ColorName(goal.subject));
    }
  }
  EXPECT_EQ(seen.size(), 2u * kNumColors * kNumRelations + kNumRegions + kNumColors + kNumColors);
}

TEST(Goal, EqualityIgnoresFieldsTheKindDoesNotUse) {
  Goal a = Goal::MakeRegion(Color::kRed, Region::kBack);
  Goal b = a;
  b.reference = Color::kBlue;
  b.relation = Relation::kBehind;
  EXPECT_EQ(a, b);
  EXPECT_NE(a, Goal::MakeRegion(Color::kRed, Region::kFront));
  EXPECT_EQ(GoalKey(a), "region:red:back");
  EXPECT_EQ(GoalKey(Goal::MakeRelation(Color::kRed, Relation::kInFrontOf, Color::kBlue)),
            "relation:red:in_front_of:blue");
  EXPECT_EQ(GoalKey(Goal::MakeRegion(Color::kGreen, Region::kFrontLeftCorner)),
            "region:green:front_left_corner");
}

TEST(Observation, EncodeDecodeRoundTrip) {
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kPurple, Color::kRed, Color::kYellow};
  state.positions[0] = {0.1, -0.2};
  state.positions[1] = {-0.3, 0.05};
  state.positions[2] = {0.0, 0.25};
  state.pusher = {0.2, 0.2};
  std::vector<float> observation(ObservationSize(3));
  EXPECT_EQ(observation.size(), 23u);
  EncodeObservation(state, observation.data());
  EXPECT_FLOAT_EQ(observation[0], 0.1f);
  EXPECT_FLOAT_EQ(observation[2 + 4], 1.0f);  // slot 0 is purple
  EXPECT_FLOAT_EQ(observation[21], 0.2f);     // pusher x
  WorldState decoded;
  ASSERT_EQ(DecodeObservation(observation.data(), 3, &decoded), "");
  EXPECT_EQ(decoded.colors, state.colors);
  EXPECT_NEAR(decoded.positions[1].x(), -0.3, 1e-6);
  EXPECT_NEAR(decoded.pusher.y(), 0.2, 1e-6);
}

TEST(Observation, DecodeRejectsBadVectors) {
  WorldState state;
  state.num_blocks = 2;
  state.colors = {Color::kRed, Color::kBlue};
  std::vector<float> observation(ObservationSize(2));
  EncodeObservation(state, observation.data());
  WorldState decoded;

  std::vector<float> two_hot = observation;
  two_hot[2 + 1] = 1.0f;
  EXPECT_NE(DecodeObservation(two_hot.data(), 2, &decoded).find("not one-hot"), std::string::npos);

  std::vector<float> repeated = observation;
  std::fill(repeated.begin() + 9, repeated.begin() + 14, 0.0f);
  repeated[9] = 1.0f;  // slot 1 red as well
  EXPECT_NE(DecodeObservation(repeated.data(), 2, &decoded).find("repeated"), std::string::npos);

  std::vector<float> nan = observation;
  nan[7] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(DecodeObservation(nan.data(), 2, &decoded).find("not finite"), std::string::npos);
}

}  // namespace
}  // namespace higher
