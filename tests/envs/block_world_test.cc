#include "envs/block_world.h"

#include <gtest/gtest.h>

#include "envs/language.h"

namespace higher {
namespace {

std::shared_ptr<const WorldModel> Model(EnvConfig config = {}) {
  return std::make_shared<const WorldModel>(config);
}

// Red at the origin, blue and green well out of its way.
WorldState SpreadScene() {
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kRed, Color::kBlue, Color::kGreen};
  state.positions[0] = {0, 0};
  state.positions[1] = {-0.3, 0.3};
  state.positions[2] = {0.3, -0.3};
  state.pusher = {-0.3, -0.3};
  return state;
}

int PushAction(int slot, int direction) { return slot * kNumDirections + direction; }

TEST(WorldModel, CompilesTheGeneratedMjcf) {
  auto model = Model();
  EXPECT_NE(model->xml().find("<mujoco"), std::string::npos);
  EXPECT_EQ(model->model()->nu, 2);                      // two pusher servos
  EXPECT_EQ(model->model()->nq, 3 * 7 + 2);              // free joints + two slides
  EXPECT_EQ(model->model()->opt.timestep, 0.01);
}

TEST(WorldModel, RejectsInvalidConfig) {
  EnvConfig config;
  config.num_blocks = 9;
  EXPECT_THROW(WorldModel{config}, ConfigError);
}

TEST(BlockWorld, SameSeedSameObservationsAfterSameActions) {
  auto model = Model();
  BlockWorld a(model), b(model);
  std::vector<float> obs_a(a.observation_size()), obs_b(b.observation_size());
  a.Reset(42, obs_a.data());
  b.Reset(42, obs_b.data());
  EXPECT_EQ(obs_a, obs_b);
  EXPECT_EQ(a.goal(), b.goal());
  std::mt19937_64 rng(7);
  for (int step = 0; step < 8; ++step) {
    const int action = static_cast<int>(rng() % a.num_actions());
    StepResult ra, rb;
    a.Step(action, obs_a.data(), &ra);
    b.Step(action, obs_b.data(), &rb);
    ASSERT_EQ(obs_a, obs_b) << "step " << step;
  }
  std::vector<float> other(a.observation_size());
  a.Reset(43, other.data());
  b.Reset(42, obs_b.data());
  EXPECT_NE(other, obs_b);
}

TEST(BlockWorld, ResetDrawsDistinctColoursSeparatedBlocksAndAnOpenTask) {
  auto model = Model();
  BlockWorld world(model);
  std::vector<float> observation(world.observation_size());
  for (uint64_t seed = 0; seed < 50; ++seed) {
    world.Reset(seed, observation.data());
    const WorldState state = world.State();
    for (int i = 0; i < state.num_blocks; ++i) {
      EXPECT_LT(std::abs(state.positions[i].x()), 0.4);
      EXPECT_LT(std::abs(state.positions[i].y()), 0.4);
      for (int j = 0; j < i; ++j) {
        EXPECT_NE(state.colors[i], state.colors[j]);
        EXPECT_GE((state.positions[i] - state.positions[j]).norm(), model->config().min_separation);
      }
    }
    EXPECT_FALSE(world.oracle().Satisfied(world.goal(), state)) << seed;
    EXPECT_EQ(SplitOf(world.goal()), GoalSplit::kTrain);
    WorldState decoded;
    ASSERT_EQ(DecodeObservation(observation.data(), 3, &decoded), "");
    EXPECT_EQ(decoded.colors, state.colors);
  }
}

TEST(BlockWorld, HeldoutWorldDrawsHeldoutGoals) {
  BlockWorld world(Model(), GoalSplit::kHeldout);
  std::vector<float> observation(world.observation_size());
  for (uint64_t seed = 0; seed < 20; ++seed) {
    world.Reset(seed, observation.data());
    EXPECT_EQ(SplitOf(world.goal()), GoalSplit::kHeldout);
  }
}

TEST(BlockWorld, PushMovesThePushedBlockAlongTheDirectionOnly) {
  auto model = Model();
  BlockWorld world(model);
  std::vector<float> observation(world.observation_size());
  for (int direction = 0; direction < kNumDirections; ++direction) {
    world.SetState(SpreadScene());
    StepResult result;
    world.Step(PushAction(0, direction), observation.data(), &result);
    const WorldState after = world.State();
    const Eigen::Vector2d moved = after.positions[0];
    const Eigen::Vector2d along = PushDirection(direction);
    EXPECT_GT(moved.dot(along), 0.10) << "direction " << direction;  // a push moves ~0.16 m
    EXPECT_LT(moved.dot(along), 0.25) << "direction " << direction;
    EXPECT_LT(std::abs(moved.x() * along.y() - moved.y() * along.x()), 0.02) << direction;
    for (int slot = 1; slot < 3; ++slot) {
      EXPECT_LT((after.positions[slot] - SpreadScene().positions[slot]).norm(), 1e-3);
    }
    EXPECT_EQ(result.physics_steps, 40);
  }
}

TEST(BlockWorld, BlocksPushedIntoAWallStayOnTheTable) {
  BlockWorld world(Model());
  std::vector<float> observation(world.observation_size());
  WorldState state = SpreadScene();
  state.positions[0] = {0.33, 0};
  world.SetState(state);
  StepResult result;
  for (int i = 0; i < 3; ++i) world.Step(PushAction(0, 0), observation.data(), &result);
  EXPECT_LT(world.State().positions[0].x(), 0.4);
  EXPECT_GT(world.State().positions[0].x(), 0.3);
}

// In this scene, pushing the purple block right against the wall once made the contact solver
// throw it at 14 m/s as the pusher retreated: over the table's edge, then on through the
// opposite wall (data generate wrote a state its own reader refused). It now stays against
// the wall, and the scene's next push is an ordinary one.
TEST(BlockWorld, ABlockTheContactSolverThrowsIsPutBackAtRest) {
  BlockWorld world(Model());
  std::vector<float> observation(world.observation_size());
  world.Reset(10482266679331858790ULL, observation.data());
  ASSERT_NEAR(world.State().positions[1].x(), 0.297, 1e-3);
  StepResult result;
  for (const int action : {PushAction(1, 0), PushAction(2, 6)}) {
    world.Step(action, observation.data(), &result);
    EXPECT_GT(world.State().positions[1].x(), 0.35);
    EXPECT_LE(world.State().positions[1].x(), world.config().table_size / 2);
  }
}

TEST(BlockWorld, TerminatedWhenTheGoalHolds) {
  BlockWorld world(Model());
  std::vector<float> observation(world.observation_size());
  WorldState state = SpreadScene();
  state.positions[0] = {-0.2, 0};  // left side; one push right reaches the centre
  world.SetState(state);
  world.SetGoal(Goal::MakeRegion(Color::kRed, Region::kCentre));
  StepResult result;
  world.Step(PushAction(0, 0), observation.data(), &result);
  EXPECT_TRUE(result.terminated);
  EXPECT_FALSE(result.truncated);
  EXPECT_EQ(result.reward, 1.0f);
}

TEST(BlockWorld, TruncatedAtTheStepLimitWhileTheGoalIsFalse) {
  EnvConfig config;
  config.max_steps = 3;
  BlockWorld world(Model(config));
  std::vector<float> observation(world.observation_size());
  world.SetState(SpreadScene());
  world.SetGoal(Goal::MakeRegion(Color::kRed, Region::kBackRightCorner));
  StepResult result;
  for (int step = 1; step <= 3; ++step) {
    world.Step(PushAction(1, 2), observation.data(), &result);  // pushes blue, not red
    EXPECT_FALSE(result.terminated);
    EXPECT_EQ(result.truncated, step == 3) << step;
    EXPECT_EQ(result.reward, 0.0f);
  }
}

TEST(BlockWorld, InvalidActionsThrow) {
  BlockWorld world(Model());
  std::vector<float> observation(world.observation_size());
  world.Reset(1, observation.data());
  StepResult result;
  EXPECT_THROW(world.Step(-1, observation.data(), &result), std::out_of_range);
  EXPECT_THROW(world.Step(world.num_actions(), observation.data(), &result), std::out_of_range);
  const float velocity[2] = {1, 0};
  EXPECT_THROW(world.StepContinuous(velocity, observation.data(), &result), std::logic_error);
}

TEST(BlockWorld, ContinuousModeMovesThePusherAndPushesBlocks) {
  EnvConfig config;
  config.action_mode = ActionMode::kContinuous;
  config.max_steps = 50;
  BlockWorld world(Model(config));
  std::vector<float> observation(world.observation_size());
  WorldState state = SpreadScene();
  state.pusher = {-0.1, 0};  // just left of red
  world.SetState(state);
  const float right[2] = {1, 0};
  StepResult result;
  for (int i = 0; i < 5; ++i) world.StepContinuous(right, observation.data(), &result);
  // 5 x 10 steps at 0.5 m/s: the pusher travels ~0.25 m, the red block goes right with it.
  const WorldState after = world.State();
  EXPECT_GT(after.pusher.x(), 0.05);
  EXPECT_NEAR(after.pusher.y(), 0, 0.01);
  EXPECT_GT(after.positions[0].x(), 0.05);
  EXPECT_EQ(result.physics_steps, 10);
  EXPECT_FALSE(result.truncated);
  const float nan[2] = {std::nanf(""), 0};
  world.StepContinuous(nan, observation.data(), &result);  // non-finite: treated as 0
  EXPECT_TRUE(std::isfinite(observation[0]));
}

}  // namespace
}  // namespace higher
