#include "envs/expert.h"

#include <gtest/gtest.h>

namespace higher {
namespace {

WorldState Scene(Eigen::Vector2d red, Eigen::Vector2d blue) {
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kRed, Color::kBlue, Color::kGreen};
  state.positions[0] = red;
  state.positions[1] = blue;
  state.positions[2] = {0.3, 0.3};
  state.pusher = {-0.3, 0.3};
  return state;
}

// Steps the expert until the goal holds or the step limit; returns whether it held.
bool Solve(const Goal& goal, const WorldState& scene) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  const ExpertPolicy expert(*model);
  BlockWorld world(model);
  world.SetState(scene);
  world.SetGoal(goal);
  std::vector<float> observation(world.observation_size());
  StepResult result;
  do {
    world.Step(expert.Act(world.State(), goal), observation.data(), &result);
  } while (!result.terminated && !result.truncated);
  return result.terminated;
}

TEST(ExpertPolicy, CalibratesThePushDistance) {
  const WorldModel model{EnvConfig{}};
  const double distance = ExpertPolicy(model).push_distance();
  EXPECT_GT(distance, 0.12);
  EXPECT_LT(distance, 0.22);
}

TEST(ExpertPolicy, SolvesAHandPlacedRelation) {
  // Red far to the right of blue; it must end left of it.
  EXPECT_TRUE(Solve(Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue),
                    Scene({0.25, -0.2}, {-0.1, 0.0})));
}

TEST(ExpertPolicy, SolvesAHandPlacedRegionAndNear) {
  EXPECT_TRUE(Solve(Goal::MakeRegion(Color::kRed, Region::kBackLeftCorner), Scene({0.25, -0.25}, {0, 0})));
  EXPECT_TRUE(Solve(Goal::MakeNear(Color::kBlue, Color::kRed), Scene({-0.25, -0.25}, {0.2, 0.1})));
}

TEST(ExpertPolicy, ChoosesAPushThatMovesTheSubjectTowardsTheTarget) {
  const WorldModel model{EnvConfig{}};
  const ExpertPolicy expert(model);
  // Red in the left side, goal centre: the one push right.
  const int action = expert.Act(Scene({-0.2, 0}, {0.2, 0.25}), Goal::MakeRegion(Color::kRed, Region::kCentre));
  EXPECT_EQ(action, 0 * kNumDirections + 0);
}

}  // namespace
}  // namespace higher
