// A scripted expert for discrete pushes. It sees the true state and plans a few pushes ahead
// with a simple model of a push (the block slides a calibrated distance along the push,
// stopping at the walls), re-planning after every real push. It gives demonstrations and an
// upper bound for evaluation.
#pragma once

#include "envs/block_world.h"

namespace higher {

class ExpertPolicy {
 public:
  // Calibrates the push distance with one simulated push on the model.
  explicit ExpertPolicy(const WorldModel& model);

  // The push (slot * kNumDirections + direction) that best advances the goal.
  int Act(const WorldState& state, const Goal& goal) const;
  double push_distance() const { return push_distance_; }

 private:
  // Cost of a predicted state: 0 when the goal holds with a safety margin, else the
  // subject's distance to a point where it would hold.
  double Cost(const WorldState& state, const Goal& goal) const;
  double Search(const WorldState& state, const Goal& goal, int depth) const;
  WorldState Predict(const WorldState& state, int action) const;

  EnvConfig config_;
  Oracle strict_;  // the oracle with thresholds tightened by the margin
  double push_distance_ = 0;
};

}  // namespace higher
