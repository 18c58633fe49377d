#include "agent/rank_agreement.h"

#include <stdexcept>
#include <vector>

#include "agent/checkpoint.h"
#include "agent/distributed.h"
#include "agent/run_directory.h"

namespace higher {

namespace {

// What every rank of a group must have been started with: the config and the options that shape
// the run (not where it is written).
nlohmann::json RankAgreement(const TrainOptions& options) {
  const std::vector<std::string> instructions = InstructionTexts(options);
  nlohmann::json agreement = RunConfig(options);
  agreement["extra_config"] = options.extra_config;
  agreement["options"] = {{"relabel", static_cast<int>(options.relabel)},
                          {"steps", options.steps},
                          {"seed", options.seed},
                          {"resume", options.resume},
                          {"offline", options.offline},
                          {"from", options.from},
                          {"datasets", options.datasets},
                          {"instructions", instructions},
                          {"world_size", options.ranks->size()}};
  return agreement;
}

// A resumed run keeps its number of ranks: each rank's envs and replay shard are in the checkpoint.
void CheckWorldSize(const TrainOptions& options, const std::map<std::string, std::string>& sections,
                    const std::string& checkpoint_path, int world) {
  if (!options.resume) return;
  const int trained_on = nlohmann::json::parse(RequireSection(sections, "meta", checkpoint_path)).value("world_size", 1);
  if (trained_on == world) return;
  throw std::runtime_error("--resume: " + options.out + " was trained on " + std::to_string(trained_on) +
                           (trained_on == 1 ? " rank (one process); resume it without --workers" :
                                              " ranks; resume it with --workers " + std::to_string(trained_on)) +
                           " (or --world-size " + std::to_string(trained_on) +
                           "): each rank's envs and replay shard are in its checkpoint");
}

}  // namespace

std::map<std::string, std::string> JoinRun(const TrainOptions& options, const std::string& checkpoint_path) {
  RankGroup* ranks = options.ranks;
  if (ranks == nullptr) {
    std::map<std::string, std::string> sections = OpenCheckpoint(options, checkpoint_path);
    CheckWorldSize(options, sections, checkpoint_path, 1);
    return sections;
  }
  if (ranks->rank() > 0) {
    ranks->Send(RankAgreement(options).dump(), 0);
    std::map<std::string, std::string> sections = UnpackSections(ranks->Receive(0), "rank 0's answer");
    if (sections.count("error") > 0) throw std::runtime_error(sections["error"]);
    return sections;
  }
  std::map<std::string, std::string> sections;
  std::string error;
  try {
    const nlohmann::json mine = RankAgreement(options);
    std::vector<nlohmann::json> theirs;  // every rank's, before any is judged
    for (int r = 1; r < ranks->size(); ++r) theirs.push_back(nlohmann::json::parse(ranks->Receive(r)));
    for (int r = 1; r < ranks->size(); ++r) {
      const ConfigDifference d = FirstDifference(mine, theirs[r - 1], "", /*every_key=*/true);
      if (!d.key.empty()) {
        throw std::runtime_error("rank " + std::to_string(r) + " was started differently from rank 0: " + d.key + " is " +
                                 d.right + " there but " + d.left + " on rank 0; start every rank with the same command");
      }
    }
    sections = OpenCheckpoint(options, checkpoint_path);
    CheckWorldSize(options, sections, checkpoint_path, ranks->size());
  } catch (const std::exception& e) {
    error = e.what();
  }
  // Each rank's answer; its state leaves rank 0's sections.
  for (int r = 1; r < ranks->size(); ++r) {
    CheckpointSections answer;
    if (!error.empty()) {
      answer = {{"error", error}};
    } else if (options.resume) {
      const std::string name = "rank" + std::to_string(r);
      for (auto& [key, bytes] : UnpackSections(RequireSection(sections, name, checkpoint_path), checkpoint_path + ": " + name)) {
        answer.emplace_back(key, std::move(bytes));
      }
      answer.emplace_back("tokenizer", sections.at("tokenizer"));
      answer.emplace_back("learner", RequireSection(sections, "learner", checkpoint_path));
      sections.erase(name);
    }
    ranks->Send(PackSections(answer), r);
  }
  if (!error.empty()) throw std::runtime_error(error);
  return sections;
}

}  // namespace higher
