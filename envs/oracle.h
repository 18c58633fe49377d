// The oracle: knows the block world's predicates. It supervises (task sampling, rewards,
// oracle hindsight labels) and evaluates; the learned generator never sees it.
#pragma once

#include <optional>
#include <random>
#include <string>
#include <vector>

#include "envs/config.h"
#include "envs/goal.h"
#include "envs/language.h"

namespace higher {

class Oracle {
 public:
  explicit Oracle(const EnvConfig& config);

  // Whether the goal holds in the state; false when a named block is not in the scene.
  bool Satisfied(const Goal& goal, const WorldState& state) const;
  // Every goal true in the state, in a fixed order (kind, subject slot, ...).
  std::vector<Goal> Enumerate(const WorldState& state) const;
  // Goals true at the end and false at the start: the hindsight labels of a trajectory.
  std::vector<Goal> Achieved(const WorldState& start, const WorldState& end) const;
  // Every goal expressible about the scene's blocks, true or not.
  std::vector<Goal> Candidates(const WorldState& state) const;

  // The 3 x 3 region that contains a point.
  Region RegionOf(const Eigen::Vector2d& position) const;

 private:
  double table_size_;
  double relation_cos_;
  double relation_distance_;
  double near_distance_;
};

// Whether the blocks a goal names are in the scene.
bool GoalBlocksPresent(const Goal& goal, const WorldState& state);
// Whether a goal can be asked of the scene: the blocks it names are in it and it does not hold yet.
bool GoalOpen(const Oracle& oracle, const Goal& goal, const WorldState& state);

// The oracle's verdict on a text that says what was achieved between two observations: the
// goal kind it names (kVerdictUnparsed when the grammar does not parse it) and whether that goal
// holds at the end and not at the start. The empty text says nothing was achieved
// (kVerdictNothing): right when no goal holds at the end that did not at the start. It
// measures learned descriptions; it never makes them.
constexpr int kVerdictUnparsed = kNumGoalKinds;
constexpr int kVerdictNothing = kNumGoalKinds + 1;
constexpr int kNumVerdictKinds = kNumGoalKinds + 2;
struct DescriptionVerdict {
  int kind = kVerdictUnparsed;
  bool achieved = false;
};
DescriptionVerdict JudgeDescription(const Oracle& oracle, const std::string& text, const float* start,
                                    const float* end, int num_blocks);
// The same for a text already parsed: `parsed` is Parse(text).
DescriptionVerdict JudgeDescription(const Oracle& oracle, const std::string& text, const ParseResult& parsed,
                                    const float* start, const float* end, int num_blocks);
// A verdict kind's name: the goal kind's, "unparsed" or "nothing".
const char* VerdictKindName(int kind);

// Every goal the palette allows (145: 80 relation, 45 region, 20 near), in Candidates' order.
std::vector<Goal> AllGoals();

// Draws tasks: a goal kind by the config's weights, then a goal of that kind from the split
// that is false in the given state.
class TaskSampler {
 public:
  TaskSampler(const EnvConfig& config, GoalSplit split);
  // nullopt when no goal of any weighted kind is false in the state (the caller redraws).
  std::optional<Goal> Sample(const WorldState& state, std::mt19937_64& rng) const;
  GoalSplit split() const { return split_; }
  // Restricts sampling to a single kind (used to measure each kind separately).
  void SetOnlyKind(GoalKind kind);

 private:
  Oracle oracle_;
  GoalSplit split_;
  std::array<double, kNumGoalKinds> weights_;
};

}  // namespace higher
