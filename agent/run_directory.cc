#include "agent/run_directory.h"

#include <ctime>
#include <filesystem>
#include <set>

#include "agent/checkpoint.h"
#include "agent/distributed.h"
#include "agent/training_run.h"
#include "base/random_state.h"
#include "envs/language.h"

namespace higher {

namespace {

// Keys that say how a run is executed or measured, not what it learns: a resume may change them.
bool ExecutionKey(const std::string& key) {
  return key == "agent.actor_thread" || key == "agent.env_threads" || key == "agent.eval_episodes" ||
         key == "agent.eval_every";
}

uint64_t WeightsChecksum(const Learner& learner) {
  const std::vector<float> weights = learner.Weights();
  return Checksum(reinterpret_cast<const char*>(weights.data()), weights.size() * sizeof(float));
}

}  // namespace

int RankOf(const TrainOptions& options) { return options.ranks != nullptr ? options.ranks->rank() : 0; }

std::vector<std::string> InstructionTexts(const TrainOptions& options) {
  std::vector<std::string> texts;
  for (const auto& instruction : options.instructions) texts.push_back(instruction.first);
  return texts;
}

bool PrepareRunDirectory(const TrainOptions& options) {
  UseOneComputeThread();
  if (RankOf(options) > 0) return true;
  if (options.resume && !std::filesystem::is_directory(options.out)) {
    throw std::runtime_error("--resume: " + options.out + " does not exist (start without --resume for a new run)");
  }
  std::filesystem::create_directories(options.out);
  return true;
}

std::map<std::string, std::string> OpenCheckpoint(const TrainOptions& options, const std::string& checkpoint_path) {
  // Temporaries of writes a killed process never finished (their targets are intact).
  RemoveStaleTemporaries(options.out);
  if (!options.resume && std::filesystem::exists(checkpoint_path)) {
    throw std::runtime_error(options.out + " already holds a run; pass --resume to continue it or pick another --out");
  }
  if (options.resume && !std::filesystem::exists(checkpoint_path)) {
    throw std::runtime_error("--resume: " + checkpoint_path +
                             " does not exist, so there is nothing to continue (start without --resume for a new run)");
  }
  if (!options.resume) return {};
  return ReadCheckpoint(checkpoint_path);
}

ConfigDifference FirstDifference(const nlohmann::json& a, const nlohmann::json& b, const std::string& prefix,
                                 bool every_key) {
  if (!a.is_object() || !b.is_object()) return a == b ? ConfigDifference{} : ConfigDifference{prefix, a.dump(), b.dump()};
  std::set<std::string> keys;
  for (const auto& item : a.items()) keys.insert(item.key());
  for (const auto& item : b.items()) keys.insert(item.key());
  for (const std::string& key : keys) {
    const std::string path = prefix.empty() ? key : prefix + "." + key;
    if (!every_key && ExecutionKey(path)) continue;
    if (!a.contains(key) || !b.contains(key)) {
      return {path, a.contains(key) ? a[key].dump() : "(absent)", b.contains(key) ? b[key].dump() : "(absent)"};
    }
    ConfigDifference inner = FirstDifference(a[key], b[key], path, every_key);
    if (!inner.key.empty()) return inner;
  }
  return {};
}

nlohmann::json RunConfig(const TrainOptions& options) {
  return {{"env", EnvConfigToJson(options.env)},
          {"agent", AgentConfigToJson(options.agent)},
          {"tokenizer", TokenizerConfigToJson(options.tokenizer)}};
}

nlohmann::json RunConfigFile(const TrainOptions& options) {
  nlohmann::json config = RunConfig(options);
  config.update(options.extra_config);
  return config;
}

Tokenizer RunTokenizer(const TrainOptions& options, const std::map<std::string, std::string>& sections,
                       const std::string& checkpoint_path) {
  if (!options.resume) return Tokenizer::Train(GrammarCorpus(), options.tokenizer);
  return Tokenizer::FromBytes(RequireSection(sections, "tokenizer", checkpoint_path), options.tokenizer.max_length);
}

void TrainingRun::Restore() {
  const nlohmann::json meta = nlohmann::json::parse(RequireSection(sections_, "meta", checkpoint_path_));
  if (!meta.contains("actor_rng") || !meta.contains("stored_ids")) {
    throw std::runtime_error(checkpoint_path_ + ": made before training had an actor thread (no actor_rng); "
                                                "it cannot be resumed: start a new run");
  }
  CheckResumedConfig(meta);
  // Networks, buffer and source.
  learner_.Deserialize(RequireSection(sections_, "learner", checkpoint_path_));
  if (actor_ != &learner_) actor_->CopyOnlineFrom(learner_);
  replay_.Deserialize(RequireSection(sections_, "replay", checkpoint_path_));
  // Counters and random streams.
  SetRngState(meta.at("rng"), &learner_rng_);
  SetRngState(meta.at("actor_rng"), &actor_rng_);
  stored_ids_ = meta.at("stored_ids").get<std::vector<int64_t>>();
  env_steps_ = meta.at("env_steps");
  episodes_ = meta.at("episodes");
  nonfinite_ = meta.at("nonfinite_updates");
  owed_updates_ = meta.at("owed_updates");
  wall_before_ = meta.at("wall_s");
  first_relabel_step_ = meta.value("first_relabel_env_steps", int64_t{-1});
  evaluation_due_ = meta.value("evaluation_due", false);
  if (meta.contains("recent_outcomes")) {
    const std::vector<int> recent = meta["recent_outcomes"].get<std::vector<int>>();
    recent_.assign(recent.begin(), recent.end());
  }
  // Older checkpoints (before exact resume) lack these: those runs begin new episodes on resume.
  if (meta.contains("in_flight")) in_flight_ = meta["in_flight"];
  if (meta.contains("since_evaluation")) {
    const nlohmann::json& since = meta["since_evaluation"];
    loss_sum_ = since.at("loss_sum");
    q_sum_ = since.at("q_sum");
    update_count_ = since.at("updates");
    relabelled_ = since.at("relabelled");
    sampled_ = since.at("sampled");
    nonfinite_in_a_row_ = since.at("nonfinite_in_a_row");
    judged_ = since.at("judged").get<decltype(judged_)>();
    correct_ = since.at("correct").get<decltype(correct_)>();
  }
  if (source_ != nullptr && sections_.count("relabel") > 0) source_->Deserialize(sections_.at("relabel"));
  if (source_ != nullptr) source_->Publish();
  if (options_.steps <= env_steps_ && !evaluation_due_) {
    throw std::runtime_error("--resume --steps " + std::to_string(options_.steps) + ": " + options_.out +
                             " is already at " + std::to_string(env_steps_) + " " + Unit() + "; give more steps to continue");
  }

  // Evaluations after the checkpoint (a killed run wrote them) are done again, so their lines go.
  if (rank_ > 0) {
    sections_.clear();
    return;
  }
  int dropped = 0;
  const char* position = options_.offline ? "updates" : "env_steps";
  const int64_t checkpointed = options_.offline ? learner_.updates() : env_steps_;
  for (const nlohmann::json& line : ReadMetricsLines(options_.out)) {
    if (line.value(position, int64_t{0}) <= checkpointed) {
      metric_lines_.push_back(line.dump());
    } else {
      ++dropped;
    }
  }
  if (dropped > 0 && options_.on_message) {
    options_.on_message(std::to_string(dropped) + " line" + (dropped == 1 ? "" : "s") + " of " + metrics_path_ +
                        " came after the checkpoint (at " + std::to_string(env_steps_) + " " + Unit() + ") and " +
                        (dropped == 1 ? "is" : "are") + " dropped: evaluations run again");
  }
  sections_.clear();  // restored: the replay section alone can be hundreds of MB
}

void TrainingRun::CheckResumedConfig(const nlohmann::json& meta) const {
  // The relabel source: one per run.
  const std::string trained_with = meta.value("relabel", "");
  if (!trained_with.empty() && trained_with != relabel_name_) {
    throw std::runtime_error("--resume --relabel " + std::string(relabel_name_) + ": " + options_.out +
                             " was trained with --relabel " + trained_with +
                             "; a run keeps its source: resume with --relabel " + trained_with);
  }
  // The config: the checkpoint's, which this command's and config.json must agree with. A key
  // the checkpoint lacks was added to the program after the run started, with a default that
  // keeps what runs did before it: the run had that default.
  if (!meta.contains("config")) return;
  nlohmann::json recorded = meta["config"];
  const nlohmann::json defaults = RunConfig(TrainOptions{});  // every key at its default
  for (const auto& [section, keys] : defaults.items()) {
    if (!recorded.contains(section) || !recorded[section].is_object()) continue;
    for (const auto& [key, value] : keys.items()) {
      if (!recorded[section].contains(key)) recorded[section][key] = value;
    }
  }
  const ConfigDifference changed = FirstDifference(recorded, run_config_);
  if (!changed.key.empty()) {
    throw std::runtime_error("--resume: " + changed.key + " is " + changed.right + " in this command's config but " +
                             changed.left + " in " + checkpoint_path_ +
                             "; resume with the --config and --set the run started with (" + options_.out + "/config.json)");
  }
  // config.json (rank 0's) carries more sections than the checkpoint (the generator's); the
  // checkpoint's must be there as they were.
  if (rank_ > 0) return;
  const std::string config_path = options_.out + "/config.json";
  std::string text;
  if (!ReadFile(config_path, &text)) throw std::runtime_error(config_path + ": missing beside its checkpoint");
  const nlohmann::json on_disk = nlohmann::json::parse(text, nullptr, false);
  if (on_disk.is_discarded()) throw std::runtime_error(config_path + ": not JSON (it was changed after the run started)");
  for (const auto& item : meta["config"].items()) {  // as the checkpoint wrote them, as config.json did
    const ConfigDifference edited = FirstDifference(item.value(), on_disk.value(item.key(), nlohmann::json()), item.key());
    if (!edited.key.empty()) {
      throw std::runtime_error(config_path + ": " + edited.key + " is " + edited.right + " but the checkpoint was trained with " +
                               edited.left + "; the file was changed after the run started (put it back, or start a new run)");
    }
  }
}

void TrainingRun::RecordCommand() const {
  if (rank_ > 0 || options_.command.empty()) return;
  const std::string path = options_.out + "/commands.txt";
  std::string commands;
  if (std::filesystem::exists(path) && !ReadFile(path, &commands)) throw std::runtime_error(path + ": cannot read");
  const std::time_t now = std::time(nullptr);
  char when[32];
  std::strftime(when, sizeof(when), "%Y-%m-%d %H:%M:%S UTC", std::gmtime(&now));
  std::error_code unknown;
  const std::string where = std::filesystem::current_path(unknown).string();
  commands += std::string("# ") + when + (options_.resume ? ", resumed at " + std::to_string(env_steps_) + " " + Unit() : "") +
              (options_.restart_cause.empty() ? "" : ", " + options_.restart_cause) + (where.empty() ? "" : ", in " + where) +
              "\n" + options_.command + "\n";
  WriteFileAtomically(path, commands);
}

// Everything needed to resume or to act, in one file with a checksum.
void TrainingRun::Checkpoint(double wall) {
  const nlohmann::json meta = {{"format", "higher.checkpoint/1"},
                               {"env_steps", env_steps_},
                               {"episodes", episodes_},
                               {"nonfinite_updates", nonfinite_},
                               {"owed_updates", owed_updates_},
                               {"wall_s", wall},
                               {"seed", options_.seed},
                               {"relabel", relabel_name_},
                               {"offline", options_.offline},
                               {"from", options_.from},
                               {"instructions", InstructionTexts(options_)},
                               {"first_relabel_env_steps", first_relabel_step_},
                               {"rng", RngState(learner_rng_)},
                               {"actor_rng", RngState(actor_rng_)},
                               {"stored_ids", stored_ids_},
                               {"evaluation_due", evaluation_due_},
                               {"recent_outcomes", std::vector<int>(recent_.begin(), recent_.end())},
                               {"in_flight", EpisodesInFlight()},
                               // What the next metrics line averages over (a stop between
                               // evaluations checkpoints part of it).
                               {"since_evaluation",
                                {{"loss_sum", loss_sum_},
                                 {"q_sum", q_sum_},
                                 {"updates", update_count_},
                                 {"relabelled", relabelled_},
                                 {"sampled", sampled_},
                                 {"nonfinite_in_a_row", nonfinite_in_a_row_},
                                 {"judged", judged_},
                                 {"correct", correct_}}},
                               {"config", run_config_},
                               {"world_size", world_},
                               {"weights_checksum", WeightsChecksum(learner_)}};
  // This rank's state: the counters and streams, the buffer and the source. The networks are
  // the same on every rank; rank 0 adds them, and every other rank's state as a section of its own.
  // Built by moves: a braced list would copy the replay bytes twice more (#37: 3.3x the buffer).
  CheckpointSections checkpoint;
  checkpoint.emplace_back("meta", meta.dump());
  checkpoint.emplace_back("replay", replay_.Serialize());
  if (source_ != nullptr) {
    std::string relabel_state = source_->Serialize();
    if (!relabel_state.empty()) checkpoint.emplace_back("relabel", std::move(relabel_state));
  }
  // Another rank sends its meta on its own, then its whole state, which rank 0 keeps packed.
  if (rank_ > 0) {
    ranks_->Send(meta.dump(), 0);
    ranks_->Send(PackSections(checkpoint), 0);
    return;
  }
  checkpoint.emplace_back("tokenizer", tokenizer_.bytes());
  checkpoint.emplace_back("learner", learner_.Serialize());
  for (int r = 1; r < world_; ++r) {
    // The ranks' networks must be the same bits; a rank that drifted would be saved as rank 0's.
    const uint64_t theirs = nlohmann::json::parse(ranks_->Receive(r)).at("weights_checksum");
    std::string state = ranks_->Receive(r);
    if (theirs != meta["weights_checksum"].get<uint64_t>()) {
      throw std::runtime_error("rank " + std::to_string(r) + "'s networks differ from rank 0's at " +
                               std::to_string(env_steps_) + " env steps (ranks built or run differently?); the last "
                               "checkpoint is intact");
    }
    checkpoint.emplace_back("rank" + std::to_string(r), std::move(state));
  }
  WriteCheckpoint(checkpoint_path_, checkpoint);
  if (source_ != nullptr) source_->Export(options_.out);
}

}  // namespace higher
