// The run directory of `higher train`: made before its lock, its checkpoint opened and checked
// against --resume, the config compared key by key; and what each rank's options say of the run.
// TrainingRun's restore, resume checks, command record and checkpoint (run_directory.cc) use it.
#pragma once

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "agent/train.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// This process's rank in its group (0 when it has none).
int RankOf(const TrainOptions& options);

// The --instructions a run trains on, as the agent reads them (empty: the grammar's goals).
std::vector<std::string> InstructionTexts(const TrainOptions& options);

// The run directory before its lock: it must exist on --resume, and is made otherwise. Only
// rank 0 has one: the other ranks' state goes into its checkpoints.
bool PrepareRunDirectory(const TrainOptions& options);

// Under the lock: stale temporaries go, the run's state is checked against --resume, and the
// checkpoint's sections are read when resuming.
std::map<std::string, std::string> OpenCheckpoint(const TrainOptions& options, const std::string& checkpoint_path);

// Where two configs first differ: the key (section.key) and each side's value as JSON
// ("(absent)" for a key one side lacks); an empty key when they agree.
struct ConfigDifference {
  std::string key, left, right;
};

// Keys of how a run is executed (agent.actor_thread, env_threads, eval_episodes, eval_every) are
// skipped unless `every_key`.
ConfigDifference FirstDifference(const nlohmann::json& a, const nlohmann::json& b, const std::string& prefix = "",
                                 bool every_key = false);

// The sections config.json and every checkpoint carry.
nlohmann::json RunConfig(const TrainOptions& options);

// A fresh run's tokenizer (trained on the grammar's corpus), or the checkpoint's on --resume.
Tokenizer RunTokenizer(const TrainOptions& options, const std::map<std::string, std::string>& sections,
                       const std::string& checkpoint_path);

}  // namespace higher
