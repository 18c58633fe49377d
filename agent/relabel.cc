#include "agent/relabel.h"

#include <algorithm>

#include "envs/language.h"

namespace higher {

InstructionTable::InstructionTable(const Tokenizer& tokenizer, PhrasingSplit split)
    : token_length_(tokenizer.max_length()) {
  // The same number of phrasings per goal kind; size the table for the largest.
  per_goal_ = 0;
  for (int kind = 0; kind < kNumGoalKinds; ++kind) {
    int n = 0;
    for (const Phrasing& phrasing : AllPhrasings(static_cast<GoalKind>(kind))) n += SplitOf(phrasing) == split;
    per_goal_ = std::max(per_goal_, n);
  }
  ids_.assign(static_cast<size_t>(kNumGoalIndices) * per_goal_ * token_length_, 0);
  counts_.assign(static_cast<size_t>(kNumGoalIndices) * per_goal_, 0);
  for (int index = 0; index < kNumGoalIndices; ++index) {
    const Goal goal = GoalFromIndex(index);
    if (goal.kind != GoalKind::kRegion && goal.subject == goal.reference) continue;  // no such goal
    int p = 0;
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
      if (SplitOf(phrasing) != split) continue;
      const size_t row = static_cast<size_t>(index) * per_goal_ + p;
      counts_[row] = tokenizer.EncodePadded(Realize(goal, phrasing), ids_.data() + row * token_length_);
      ++p;
    }
    count_[index] = p;
  }
}

const int32_t* InstructionTable::Tokens(const Goal& goal, int p, int* count) const {
  const size_t row = static_cast<size_t>(GoalIndex(goal)) * per_goal_ + p;
  *count = counts_[row];
  return ids_.data() + row * token_length_;
}

std::vector<int32_t> ColourTokenIds(const Tokenizer& tokenizer) {
  std::vector<int32_t> ids;
  for (int c = 0; c < kNumColors; ++c) {
    const std::vector<int> pieces = tokenizer.Ids(ColorName(static_cast<Color>(c)));
    if (pieces.size() != 1 || pieces[0] == kUnkId) return {};
    ids.push_back(pieces[0]);
  }
  return ids;
}

OracleRelabel::OracleRelabel(const EnvConfig& config, const InstructionTable& table, bool balance_kinds)
    : oracle_(config), balance_kinds_(balance_kinds), table_(table) {}

bool OracleRelabel::Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
                           HindsightGoal* goal) {
  WorldState from, to;
  DecodeObservation(episode.state(from_state), BlockCountOf(episode.observation_size), &from);
  DecodeObservation(episode.state(goal_state), BlockCountOf(episode.observation_size), &to);
  // Held-out goals are never trained on, relabels included: they measure generalisation.
  std::vector<Goal> achieved = oracle_.Achieved(from, to);
  achieved.erase(std::remove_if(achieved.begin(), achieved.end(),
                                [](const Goal& g) { return SplitOf(g) != GoalSplit::kTrain; }),
                 achieved.end());
  if (achieved.empty()) return false;
  if (balance_kinds_) {
    // Keep only the goals of one kind, drawn uniformly among the kinds present.
    std::vector<GoalKind> kinds;
    for (const Goal& goal : achieved) {
      if (std::find(kinds.begin(), kinds.end(), goal.kind) == kinds.end()) kinds.push_back(goal.kind);
    }
    const GoalKind kind = kinds[std::uniform_int_distribution<size_t>(0, kinds.size() - 1)(rng)];
    achieved.erase(std::remove_if(achieved.begin(), achieved.end(), [&](const Goal& g) { return g.kind != kind; }),
                   achieved.end());
  }
  const Goal& chosen = achieved[std::uniform_int_distribution<size_t>(0, achieved.size() - 1)(rng)];
  const int phrasing = std::uniform_int_distribution<int>(0, table_.phrasings(chosen) - 1)(rng);
  goal->tokens = table_.Tokens(chosen, phrasing, &goal->token_count);
  goal->goal_state = goal_state;
  goal->label = GoalIndex(chosen);
  return true;
}

bool OracleRelabel::Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) {
  WorldState world;
  DecodeObservation(episode.state(state), BlockCountOf(episode.observation_size), &world);
  return oracle_.Satisfied(GoalFromIndex(static_cast<int>(goal.label)), world);
}

}  // namespace higher
