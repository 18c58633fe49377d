#include "agent/mislabelling.h"

#include <cstring>
#include <stdexcept>

namespace higher {
namespace {

// How many of the fields a goal's kind uses differ between two goals of that kind.
int DifferingFields(const Goal& a, const Goal& b) {
  int differing = a.subject != b.subject;
  if (a.kind == GoalKind::kRelation) differing += a.relation != b.relation;
  if (a.kind != GoalKind::kRegion) differing += a.reference != b.reference;
  if (a.kind == GoalKind::kRegion) differing += a.region != b.region;
  return differing;
}

}  // namespace

LabelErrorKind LabelErrorKindFromName(const std::string& name) {
  if (name == "false_goal") return LabelErrorKind::kFalseGoal;
  if (name == "wrong_attribute") return LabelErrorKind::kWrongAttribute;
  throw std::invalid_argument("label error kind: expected false_goal or wrong_attribute, got \"" + name + "\"");
}

const char* LabelErrorKindName(LabelErrorKind kind) {
  return kind == LabelErrorKind::kFalseGoal ? "false_goal" : "wrong_attribute";
}

Mislabelling::Mislabelling(const EnvConfig& config, const InstructionTable& table, RelabelSource* inner, double share,
                           LabelErrorKind kind)
    : oracle_(config), table_(table), inner_(inner), share_(share), kind_(kind) {
  // Held-out goals stay out of training, wrong labels included.
  for (const Goal& goal : AllGoals()) {
    if (SplitOf(goal) == GoalSplit::kTrain) training_goals_.push_back(goal);
  }
  candidates_.reserve(training_goals_.size());
}

bool Mislabelling::Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
                          HindsightGoal* goal) {
  if (!inner_->Choose(episode, from_state, goal_state, rng, goal)) return false;
  ++relabels_;
  if (std::uniform_real_distribution<double>(0, 1)(rng) >= share_) return true;
  // A wrong goal for the state the label describes; the handle (and so the reward) stays.
  WorldState state;
  DecodeObservation(episode.state(goal->goal_state), BlockCountOf(episode.observation_size), &state);
  Goal wrong;
  if (!WrongGoal(state, inner_->SaidGoalIndex(episode, *goal), rng, &wrong)) return true;
  const int phrasing = std::uniform_int_distribution<int>(0, table_.phrasings(wrong) - 1)(rng);
  goal->tokens = table_.Tokens(wrong, phrasing, &goal->token_count);
  ++wrong_;
  return true;
}

bool Mislabelling::WrongGoal(const WorldState& state, int said, std::mt19937_64& rng, Goal* wrong) {
  candidates_.clear();
  const bool one_field = kind_ == LabelErrorKind::kWrongAttribute;
  if (one_field && said < 0) return false;  // a text the grammar does not parse has no attributes
  const Goal truth = said >= 0 ? GoalFromIndex(said) : Goal();
  for (const Goal& goal : training_goals_) {
    if (one_field && (goal.kind != truth.kind || DifferingFields(goal, truth) != 1)) continue;
    if (GoalBlocksPresent(goal, state) && !oracle_.Satisfied(goal, state)) candidates_.push_back(goal);
  }
  if (candidates_.empty()) return false;
  *wrong = candidates_[std::uniform_int_distribution<size_t>(0, candidates_.size() - 1)(rng)];
  return true;
}

bool Mislabelling::Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) {
  return inner_->Reached(episode, goal, state);
}

int Mislabelling::SaidGoalIndex(const EpisodeView& episode, const HindsightGoal& goal) {
  return inner_->SaidGoalIndex(episode, goal);
}

nlohmann::json Mislabelling::Stats() const {
  nlohmann::json stats = inner_->Stats();
  stats["relabel_errors"] = errors();
  stats["relabel_error_share"] = error_share();
  return stats;
}

std::string Mislabelling::Serialize() const {
  std::string bytes(2 * sizeof(int64_t), '\0');
  std::memcpy(bytes.data(), &relabels_, sizeof(int64_t));
  std::memcpy(bytes.data() + sizeof(int64_t), &wrong_, sizeof(int64_t));
  return bytes + inner_->Serialize();
}

void Mislabelling::Deserialize(const std::string& bytes) {
  if (bytes.size() < 2 * sizeof(int64_t)) {
    throw std::runtime_error("relabel state: " + std::to_string(bytes.size()) +
                             " bytes, fewer than the mislabelling counts' 16");
  }
  std::memcpy(&relabels_, bytes.data(), sizeof(int64_t));
  std::memcpy(&wrong_, bytes.data() + sizeof(int64_t), sizeof(int64_t));
  inner_->Deserialize(bytes.substr(2 * sizeof(int64_t)));
}

}  // namespace higher
