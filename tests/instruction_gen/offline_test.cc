#include "instruction_gen/offline.h"

#include <gtest/gtest.h>

#include "envs/config.h"
#include "envs/goal.h"

namespace higher {
namespace {

// Red, green and blue blocks at the given positions.
WorldState Scene(Eigen::Vector2d red, Eigen::Vector2d green, Eigen::Vector2d blue) {
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kRed, Color::kGreen, Color::kBlue};
  state.positions = {red, green, blue};
  return state;
}

// At the start no block is near another; at the end red sits 7 cm left of blue (inside the
// cone, within the 12 cm limit), green far from both.
const WorldState kStart = Scene({-0.3, 0.0}, {0.3, 0.3}, {0.1, 0.0});
const WorldState kEnd = Scene({0.03, 0.0}, {0.3, 0.3}, {0.1, 0.0});

RelationError ErrorOf(const Goal& described, const WorldState& start = kStart, const WorldState& end = kEnd) {
  return ClassifyRelationError(EnvConfig{}, described, start, end).error;
}

TEST(RelationErrors, NameWhatIsWrongAgainstTheAchievedRelations) {
  const Color red = Color::kRed, green = Color::kGreen, blue = Color::kBlue;
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kRightOf, blue)), RelationError::kOppositeDirection);
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kBehind, blue)), RelationError::kPerpendicularDirection);
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(green, Relation::kLeftOf, blue)), RelationError::kWrongSubject);
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kLeftOf, green)), RelationError::kWrongReference);
  // "blue left of red": blue right of red was achieved, so the roles are mixed up.
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(blue, Relation::kLeftOf, red)), RelationError::kOppositeDirection);
  // Held at the start already: the end is the start.
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kLeftOf, blue), kEnd, kEnd), RelationError::kHeldAtStart);
  // Nothing moved: no relation was achieved.
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(green, Relation::kBehind, blue), kStart, kStart), RelationError::kNoneAchieved);
}

TEST(RelationErrors, MarkDescriptionsNearTheConeOrTheDistanceLimit) {
  const EnvConfig env;
  const Goal red_right_of_blue = Goal::MakeRelation(Color::kRed, Relation::kRightOf, Color::kBlue);
  // Red 13 cm right of blue: 1 cm past the distance limit.
  const WorldState just_too_far = Scene({0.23, 0.0}, {0.3, 0.3}, {0.1, 0.0});
  EXPECT_TRUE(ClassifyRelationError(env, red_right_of_blue, kStart, just_too_far).near_threshold);
  // Red 7 cm left of blue: far from both limits of "right of".
  EXPECT_FALSE(ClassifyRelationError(env, red_right_of_blue, kStart, kEnd).near_threshold);
}

}  // namespace
}  // namespace higher
