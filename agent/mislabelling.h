// Labeller error on purpose: a relabel source that gives a share of another source's labels a
// wrong goal, so that an experiment can ask how much error hindsight survives (docs/higher.md,
// "How wrong may the labels be").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "agent/relabel.h"
#include "agent/replay.h"
#include "envs/oracle.h"

namespace higher {

// The wrong goal a mislabelled relabel says instead of the true one.
enum class LabelErrorKind {
  kFalseGoal,       // any training goal false in the goal state
  kWrongAttribute,  // a goal of the same kind with one colour, relation or region changed, false there
};
LabelErrorKind LabelErrorKindFromName(const std::string& name);  // "false_goal", "wrong_attribute"
const char* LabelErrorKindName(LabelErrorKind kind);

// Each relabel the inner source chooses is, with probability `share` (drawn from the sample's
// own stream), said as a wrong goal: a training goal whose blocks are in the scene, false in the
// goal state by the oracle, in a random training phrasing. Its reward stays the inner source's,
// so the agent is told it reached the wrong goal where it reached the true one, as a wrong
// generator tells it. A relabel with no wrong goal of the asked kind stays right, and the share
// made wrong is counted (Stats: relabel_errors, relabel_error_share).
class Mislabelling : public RelabelSource {
 public:
  Mislabelling(const EnvConfig& config, const InstructionTable& table, RelabelSource* inner, double share,
               LabelErrorKind kind);

  bool Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
              HindsightGoal* goal) override;
  bool Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) override;
  int SaidGoalIndex(const EpisodeView& episode, const HindsightGoal& goal) override;
  // The rest is the inner source's.
  void OnEpisodeStored(const EpisodeView& episode) override { inner_->OnEpisodeStored(episode); }
  void Publish() override { inner_->Publish(); }
  void Work() override { inner_->Work(); }
  void TakeIssued(std::vector<IssuedLabel>* labels) override { inner_->TakeIssued(labels); }
  nlohmann::json Stats() const override;
  std::string Serialize() const override;  // the counts, then the inner source's state
  void Deserialize(const std::string& bytes) override;
  void Export(const std::string& run_dir) const override { inner_->Export(run_dir); }

  int64_t errors() const { return wrong_; }  // relabels made wrong so far
  double error_share() const { return relabels_ > 0 ? static_cast<double>(wrong_) / relabels_ : 0.0; }

 private:
  // A wrong goal for a relabel at `state` whose true goal has index `said` (-1: unknown), or
  // false when there is none of the asked kind.
  bool WrongGoal(const WorldState& state, int said, std::mt19937_64& rng, Goal* wrong);

  Oracle oracle_;
  const InstructionTable& table_;
  RelabelSource* inner_;
  double share_;
  LabelErrorKind kind_;
  std::vector<Goal> training_goals_;
  std::vector<Goal> candidates_;  // reused by WrongGoal: no allocation per relabel
  int64_t relabels_ = 0, wrong_ = 0;
};

}  // namespace higher
