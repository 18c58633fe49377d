// Making and checking datasets: rollouts labelled by the oracle, and statistics of a file.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/records.h"
#include "envs/config.h"
#include "base/file_util.h"
#include "envs/language.h"
#include "envs/oracle.h"

namespace higher {

enum class DataPolicy { kRandom, kExpert };

struct GenerateOptions {
  int episodes = 1000;                            // rollouts
  DataPolicy policy = DataPolicy::kRandom;
  uint64_t seed = 0;                              // episode i uses a seed derived from (seed, i)
  GoalSplit split = GoalSplit::kTrain;            // which goals the tasks are drawn from
  PhrasingSplit phrasing = PhrasingSplit::kTrain; // which phrasings instructions use
  bool pairs = false;  // write pair records: (start, end, the instruction or an achieved goal)
  // Pairs only: the goal kinds to describe first, in order. A pair names an achieved goal of
  // the first listed kind that has one (else any achieved goal). Random rollouts rarely make
  // relations, so a generator trained on them seldom names one (docs/higher.md).
  std::vector<GoalKind> prefer;
  // Pairs only: from a random span of the episode (a state and a later one) instead of from its
  // start to its end, naming a goal achieved over that span, or with an empty instruction when
  // nothing was: the pairs HIGhER describes from each transition's start
  // (generator.describe_from "transition_start"), many of which achieve nothing.
  bool spans = false;
  // Episodes only: play data with no label, the policy acting for env.max_steps pushes with no
  // task (the random policy) or toward a task it is not told of (the expert), and the record
  // keeping no instruction, goal or achieved list (`data label` labels them).
  bool unlabelled = false;
  StateForm form = StateForm::kVector;
};

struct GenerateSummary {
  int64_t episodes = 0;
  int64_t records = 0;
  int64_t successes = 0;
  double seconds = 0;
};

// Rolls out options.episodes episodes and writes one record line each (pairs: one for each
// episode that achieved anything) to out. progress(done) is called after every episode.
GenerateSummary GenerateDataset(const EnvConfig& config, const GenerateOptions& options,
                                AtomicFile* out, const std::function<void(int64_t)>& progress);

// Statistics of a dataset file, gathered while streaming it.
struct DatasetStats {
  int64_t records = 0, episodes = 0, pairs = 0, successes = 0, skipped = 0;
  int64_t nothing_pairs = 0;  // pairs whose empty instruction says nothing was achieved
  std::array<int64_t, kNumGoalKinds> by_kind{};          // records per instruction goal kind
  std::array<int64_t, kNumGoalKinds> successes_by_kind{};
  std::array<int64_t, kNumRelations> by_relation{};
  std::map<int, int64_t> lengths;                        // episode length -> count
  std::map<std::string, int64_t> words;                  // instruction word -> count
  std::vector<std::string> skipped_errors;

  void Add(const Record& record);
  nlohmann::json ToJson() const;
  std::string ToText() const;
};

// Streams the file; with skip_bad, bad lines are counted instead of stopping (DataError).
DatasetStats CheckDataset(const std::string& path, bool skip_bad);

}  // namespace higher
