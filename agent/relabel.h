// Relabel sources for the block world, and the instruction token tables they draw from.
#pragma once

#include <array>
#include <vector>

#include "agent/replay.h"
#include "envs/language.h"
#include "envs/oracle.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// Token ids of every phrasing of every goal in one phrasing split, encoded once: relabelling
// looks instructions up instead of tokenizing in the sample loop.
class InstructionTable {
 public:
  InstructionTable(const Tokenizer& tokenizer, PhrasingSplit split);
  int phrasings(const Goal& goal) const { return static_cast<int>(count_[GoalIndex(goal)]); }
  // Ids (token_length of them) and their count for phrasing p of the goal.
  const int32_t* Tokens(const Goal& goal, int p, int* count) const;
  int token_length() const { return token_length_; }

 private:
  int token_length_;
  int per_goal_;
  std::vector<int32_t> ids_;     // [goal index][phrasing][token_length]
  std::vector<int32_t> counts_;  // [goal index][phrasing]
  std::array<int32_t, kNumGoalIndices> count_{};
};

// The token id of each colour word (one piece each in the grammar's tokenizer), in Color order;
// empty when some colour word is not a single piece.
std::vector<int32_t> ColourTokenIds(const Tokenizer& tokenizer);

// Oracle hindsight: the new goal is drawn from the training-split goals the oracle says hold at
// the goal state and not at the transition's start, realized with a random training phrasing; the
// reward of every relabelled transition is the oracle's verdict on the state it reaches.
// balance_kinds: draw a goal kind first (uniformly among those achieved), then a goal of it;
// else uniformly among all achieved goals (mostly regions and near: relations are rare).
class OracleRelabel : public RelabelSource {
 public:
  OracleRelabel(const EnvConfig& config, const InstructionTable& table, bool balance_kinds);
  bool Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
              HindsightGoal* goal) override;
  bool Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) override;
  int SaidGoalIndex(const EpisodeView& /*episode*/, const HindsightGoal& goal) override {
    return static_cast<int>(goal.label);
  }

 private:
  Oracle oracle_;
  bool balance_kinds_;
  const InstructionTable& table_;
};

}  // namespace higher
