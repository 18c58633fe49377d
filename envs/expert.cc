#include "envs/expert.h"

#include <algorithm>
#include <limits>

namespace higher {
namespace {

constexpr int kPlanDepth = 3;            // pushes looked ahead (24^3 predicted states)
constexpr double kStepCost = 0.02;       // m-equivalent cost of one more push
constexpr double kDistanceMargin = 0.02; // m inside the relation / near distances
constexpr double kConeMargin = 0.08;     // added to the relation cosine threshold
constexpr double kRegionMargin = 0.03;   // m inside a region's edges

EnvConfig Tightened(EnvConfig config) {
  config.relation_distance -= kDistanceMargin;
  config.near_distance -= kDistanceMargin;
  config.relation_cos = std::min(0.97, config.relation_cos + kConeMargin);
  return config;
}

}  // namespace

ExpertPolicy::ExpertPolicy(const WorldModel& model)
    : config_(model.config()), strict_(Tightened(model.config())) {
  // One push of a lone block along +x: how far it goes.
  auto shared = std::shared_ptr<const WorldModel>(&model, [](const WorldModel*) {});
  BlockWorld world(shared);
  WorldState state;
  state.num_blocks = config_.num_blocks;
  for (int slot = 0; slot < state.num_blocks; ++slot) {
    // Block 0 in the front half, pushed right; the others along the back, out of its path.
    state.colors[slot] = static_cast<Color>(slot);
    state.positions[slot] = slot == 0 ? Eigen::Vector2d(-0.1, -0.1)
                                      : Eigen::Vector2d(-0.3 + 0.15 * slot, 0.3);
  }
  state.pusher = {0.3, -0.3};
  world.SetState(state);
  std::vector<float> observation(world.observation_size());
  if (config_.action_mode == ActionMode::kDiscretePush) {
    StepResult result;
    world.Step(0, observation.data(), &result);
    push_distance_ = world.State().positions[0].x() - state.positions[0].x();
  }
}

WorldState ExpertPolicy::Predict(const WorldState& state, int action) const {
  // The pushed block slides push_distance along the push. If another block lies in its path,
  // it stops at contact and hands the rest of the travel to that block. Walls clamp both.
  WorldState next = state;
  const int slot = action / kNumDirections;
  const Eigen::Vector2d direction = PushDirection(action % kNumDirections);
  const double limit = config_.table_size / 2 - config_.block_size / 2;
  double travel = push_distance_;
  int hit = -1;
  for (int other = 0; other < state.num_blocks; ++other) {
    if (other == slot) continue;
    // Distance along the push to where the two centres come within a block's width.
    const Eigen::Vector2d offset = state.positions[other] - state.positions[slot];
    const double along = offset.dot(direction);
    const double across = std::abs(offset.x() * direction.y() - offset.y() * direction.x());
    if (along <= 0 || across >= config_.block_size) continue;
    const double contact = along - std::sqrt(config_.block_size * config_.block_size - across * across);
    if (contact < travel) {
      travel = std::max(0.0, contact);
      hit = other;
    }
  }
  auto move = [&](int index, double distance) {
    Eigen::Vector2d& position = next.positions[index];
    position = (position + distance * direction).cwiseMax(-limit).cwiseMin(limit);
  };
  move(slot, travel);
  if (hit >= 0) move(hit, push_distance_ - travel);
  return next;
}

double ExpertPolicy::Cost(const WorldState& state, const Goal& goal) const {
  const int subject = state.SlotOf(goal.subject);
  const Eigen::Vector2d& position = state.positions[subject];
  switch (goal.kind) {
    case GoalKind::kRegion: {
      // Inside the region with a margin: done; else distance to its centre.
      bool inside = true;
      for (double dx : {-kRegionMargin, kRegionMargin}) {
        for (double dy : {-kRegionMargin, kRegionMargin}) {
          inside = inside && strict_.RegionOf(position + Eigen::Vector2d(dx, dy)) == goal.region;
        }
      }
      if (inside) return 0;
      const int index = static_cast<int>(goal.region);
      const double third = config_.table_size / 3;
      const Eigen::Vector2d centre((index % 3 - 1) * third, (index / 3 - 1) * third);
      return (position - centre).norm();
    }
    case GoalKind::kRelation:
    case GoalKind::kNear: {
      if (strict_.Satisfied(goal, state)) return 0;
      // The target: beside the reference, between touching and the distance threshold.
      const Eigen::Vector2d& reference = state.positions[state.SlotOf(goal.reference)];
      const double limit = goal.kind == GoalKind::kNear ? config_.near_distance : config_.relation_distance;
      const double gap = (config_.block_size * 1.2 + limit - kDistanceMargin) / 2;
      Eigen::Vector2d direction;
      if (goal.kind == GoalKind::kRelation) {
        direction = RelationDirection(goal.relation);
      } else {
        direction = position - reference;
        direction = direction.norm() > 1e-9 ? direction.normalized() : Eigen::Vector2d(1, 0);
      }
      return (position - (reference + gap * direction)).norm();
    }
  }
  return 0;
}

double ExpertPolicy::Search(const WorldState& state, const Goal& goal, int depth) const {
  const double cost = Cost(state, goal);
  if (cost == 0 || depth == 0) return cost;
  double best = cost;  // doing nothing more is always an option in the model
  for (int action = 0; action < state.num_blocks * kNumDirections; ++action) {
    best = std::min(best, kStepCost + Search(Predict(state, action), goal, depth - 1));
  }
  return best;
}

int ExpertPolicy::Act(const WorldState& state, const Goal& goal) const {
  int best_action = 0;
  double best = std::numeric_limits<double>::infinity();
  for (int action = 0; action < state.num_blocks * kNumDirections; ++action) {
    const double value = kStepCost + Search(Predict(state, action), goal, kPlanDepth - 1);
    if (value < best) {
      best = value;
      best_action = action;
    }
  }
  return best_action;
}

}  // namespace higher
