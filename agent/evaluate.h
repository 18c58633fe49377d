// Greedy evaluation of a learner: fixed scenes per split (or a user's instructions, each in a
// scene where it is open), success by goal kind and relation with Wilson 95% intervals.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "agent/learner.h"
#include "base/stats.h"
#include "envs/block_world.h"
#include "envs/language.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// Evaluation scenes are drawn from seeds never met in training.
constexpr uint64_t kEvalSeedBase = 1000000007ULL;

struct EvalSpec {
  GoalSplit goals = GoalSplit::kTrain;
  PhrasingSplit phrasings = PhrasingSplit::kTrain;
  int episodes = 300;
  // When not empty: these (text, goal) in turn instead of sampled tasks, each in the first scene
  // (by seed) where it is open; their own text is the instruction.
  std::vector<std::pair<std::string, Goal>> instructions;
  uint64_t seed_base = kEvalSeedBase;
  // Checked after every step of the environments; when it becomes true (e.g. on SIGINT) the
  // evaluation stops at once and its result says `interrupted`. May be null.
  const std::atomic<bool>* stop = nullptr;
};

// One evaluation episode, enough to replay it: Reset(seed), SetGoal(goal), Step(actions...).
struct EvalEpisode {
  uint64_t seed = 0;
  std::string text;
  Goal goal;
  std::vector<int> actions;
  bool success = false;
  int num_blocks = 0;  // its scene's (a mixed world's episodes differ)
};

// Counts of one evaluation; rates and intervals derive from them.
struct EvalResult {
  int episodes = 0;
  int successes = 0;
  std::array<int, kNumGoalKinds> episodes_by_kind{}, successes_by_kind{};
  std::array<int, kNumRelations> episodes_by_relation{}, successes_by_relation{};
  std::array<int, kMaxBlocks + 1> episodes_by_blocks{}, successes_by_blocks{};  // by the scene's block count
  int64_t steps_of_successes = 0;  // summed over successful episodes
  bool interrupted = false;         // spec.stop ended it early: the counts are partial

  // Adds another evaluation's counts (e.g. the other half of the same episodes).
  void Add(const EvalResult& other);
  double success() const { return episodes > 0 ? static_cast<double>(successes) / episodes : 0; }
  double mean_steps_to_success() const { return successes > 0 ? static_cast<double>(steps_of_successes) / successes : 0; }
  // {"success", "success_ci95", "episodes", "by_kind", "by_kind_ci95", "episodes_by_kind",
  //  "by_relation", "by_relation_ci95", "episodes_by_relation", "mean_steps_to_success"}; kinds
  // and relations without episodes are left out. Episodes of several block counts add
  // "by_blocks", "by_blocks_ci95" and "episodes_by_blocks", keyed by the count.
  nlohmann::json ToJson() const;
};

// Runs `spec.episodes` greedy episodes on 16 environments at once; fills `episodes` (if given)
// with each one's record, in episode order. Throws std::runtime_error when an instruction is
// open in none of 1000 scenes.
EvalResult Evaluate(const Learner& learner, const std::shared_ptr<const WorldModel>& model, const Tokenizer& tokenizer,
                    const EvalSpec& spec, std::vector<EvalEpisode>* episodes = nullptr);
// In a mixed world: each episode's scene seed picks its block count (ModelForEpisode).
EvalResult Evaluate(const Learner& learner, const WorldModels& models, const Tokenizer& tokenizer, const EvalSpec& spec,
                    std::vector<EvalEpisode>* episodes = nullptr);

}  // namespace higher
