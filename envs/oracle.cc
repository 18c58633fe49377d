#include "envs/oracle.h"

#include "envs/language.h"

namespace higher {

Oracle::Oracle(const EnvConfig& config)
    : table_size_(config.table_size),
      relation_cos_(config.relation_cos),
      relation_distance_(config.relation_distance),
      near_distance_(config.near_distance) {}

Region Oracle::RegionOf(const Eigen::Vector2d& position) const {
  // Thirds of the table along each axis; points beyond the edge belong to the outer third.
  auto third = [&](double coordinate) {
    if (coordinate < -table_size_ / 6) return 0;
    if (coordinate > table_size_ / 6) return 2;
    return 1;
  };
  return static_cast<Region>(3 * third(position.y()) + third(position.x()));
}

bool Oracle::Satisfied(const Goal& goal, const WorldState& state) const {
  const int subject = state.SlotOf(goal.subject);
  if (subject < 0) return false;
  const Eigen::Vector2d& position = state.positions[subject];
  if (goal.kind == GoalKind::kRegion) return RegionOf(position) == goal.region;

  const int reference = state.SlotOf(goal.reference);
  if (reference < 0 || reference == subject) return false;
  const Eigen::Vector2d offset = position - state.positions[reference];
  const double distance = offset.norm();
  if (goal.kind == GoalKind::kNear) return distance < near_distance_;

  // Relation: inside the cone around the direction and within the distance.
  if (distance >= relation_distance_ || distance == 0.0) return false;
  return offset.dot(RelationDirection(goal.relation)) / distance > relation_cos_;
}

std::vector<Goal> Oracle::Candidates(const WorldState& state) const {
  std::vector<Goal> goals;
  const int n = state.num_blocks;
  for (int s = 0; s < n; ++s) {
    for (int r = 0; r < n; ++r) {
      if (r == s) continue;
      for (int rel = 0; rel < kNumRelations; ++rel) {
        goals.push_back(
            Goal::MakeRelation(state.colors[s], static_cast<Relation>(rel), state.colors[r]));
      }
    }
  }
  for (int s = 0; s < n; ++s) {
    for (int region = 0; region < kNumRegions; ++region) {
      goals.push_back(Goal::MakeRegion(state.colors[s], static_cast<Region>(region)));
    }
  }
  for (int s = 0; s < n; ++s) {
    for (int r = 0; r < n; ++r) {
      if (r != s) goals.push_back(Goal::MakeNear(state.colors[s], state.colors[r]));
    }
  }
  return goals;
}

std::vector<Goal> Oracle::Enumerate(const WorldState& state) const {
  std::vector<Goal> truths;
  for (const Goal& goal : Candidates(state)) {
    if (Satisfied(goal, state)) truths.push_back(goal);
  }
  return truths;
}

std::vector<Goal> Oracle::Achieved(const WorldState& start, const WorldState& end) const {
  std::vector<Goal> achieved;
  for (const Goal& goal : Enumerate(end)) {
    if (!Satisfied(goal, start)) achieved.push_back(goal);
  }
  return achieved;
}

std::vector<Goal> AllGoals() {
  WorldState palette;
  palette.num_blocks = kNumColors;
  for (int c = 0; c < kNumColors; ++c) palette.colors[c] = static_cast<Color>(c);
  return Oracle(EnvConfig{}).Candidates(palette);
}

TaskSampler::TaskSampler(const EnvConfig& config, GoalSplit split)
    : oracle_(config), split_(split), weights_(config.task_weights) {}

void TaskSampler::SetOnlyKind(GoalKind kind) {
  weights_.fill(0.0);
  weights_[static_cast<int>(kind)] = 1.0;
}

std::optional<Goal> TaskSampler::Sample(const WorldState& state, std::mt19937_64& rng) const {
  // Open goals of each kind: in the split and false now.
  std::array<std::vector<Goal>, kNumGoalKinds> open;
  for (const Goal& goal : oracle_.Candidates(state)) {
    if (SplitOf(goal) == split_ && !oracle_.Satisfied(goal, state)) {
      open[static_cast<int>(goal.kind)].push_back(goal);
    }
  }
  // Draw a kind among those with weight and at least one open goal, then a goal uniformly.
  std::array<double, kNumGoalKinds> weights{};
  double total = 0;
  for (int kind = 0; kind < kNumGoalKinds; ++kind) {
    weights[kind] = open[kind].empty() ? 0.0 : weights_[kind];
    total += weights[kind];
  }
  if (total <= 0) return std::nullopt;
  std::discrete_distribution<int> pick_kind(weights.begin(), weights.end());
  const std::vector<Goal>& goals = open[pick_kind(rng)];
  std::uniform_int_distribution<size_t> pick_goal(0, goals.size() - 1);
  return goals[pick_goal(rng)];
}

DescriptionVerdict JudgeDescription(const Oracle& oracle, const std::string& text, const float* start,
                                    const float* end, int num_blocks) {
  return JudgeDescription(oracle, text, Parse(text), start, end, num_blocks);
}

DescriptionVerdict JudgeDescription(const Oracle& oracle, const std::string& text, const ParseResult& parsed,
                                    const float* start, const float* end, int num_blocks) {
  DescriptionVerdict verdict;
  WorldState from, to;
  DecodeObservation(start, num_blocks, &from);
  DecodeObservation(end, num_blocks, &to);
  if (text.empty()) {
    verdict.kind = kVerdictNothing;
    verdict.achieved = oracle.Achieved(from, to).empty();
    return verdict;
  }
  if (!parsed.ok) return verdict;
  verdict.kind = static_cast<int>(parsed.goal.kind);
  verdict.achieved = oracle.Satisfied(parsed.goal, to) && !oracle.Satisfied(parsed.goal, from);
  return verdict;
}

const char* VerdictKindName(int kind) {
  return kind < kNumGoalKinds ? GoalKindName(static_cast<GoalKind>(kind)) : kind == kVerdictNothing ? "nothing" : "unparsed";
}

bool GoalBlocksPresent(const Goal& goal, const WorldState& state) {
  return state.SlotOf(goal.subject) >= 0 && (goal.kind == GoalKind::kRegion || state.SlotOf(goal.reference) >= 0);
}

bool GoalOpen(const Oracle& oracle, const Goal& goal, const WorldState& state) {
  return GoalBlocksPresent(goal, state) && !oracle.Satisfied(goal, state);
}

}  // namespace higher
