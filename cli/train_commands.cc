// higher train, and what the training benchmarks share with it (train_options.h)
#include <algorithm>
#include <atomic>
#include <chrono>
#include <charconv>
#include <cstdlib>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <thread>

#include "agent/checkpoint.h"
#include "agent/distributed.h"
#include "agent/train.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/progress.h"
#include "cli/train_options.h"
#include "instruction_gen/higher_relabel.h"
#include "base/file_util.h"
#include "base/text_util.h"
#include "instruction_gen/offline.h"

namespace higher {
namespace {

// Set by SIGINT / SIGTERM: training saves a checkpoint and returns at the next step.
std::atomic<bool> g_stop_requested{false};
extern "C" void RequestStop(int) { g_stop_requested.store(true); }

}  // namespace

RelabelKind ParseRelabel(const std::string& name) {
  if (name == "none") return RelabelKind::kNone;
  if (name == "higher") return RelabelKind::kHigher;
  return RelabelKind::kOracle;
}

// Trains with a progress bar; returns the last metrics line.
nlohmann::json TrainWithProgress(TrainOptions options, const std::string& label) {
  // In a group, rank 0 speaks for all (its env steps count every rank's).
  if (options.ranks != nullptr && options.ranks->rank() > 0) return Train(options);
  Progress progress(label, options.steps);
  // Offline the run counts updates, and no episode is played between evaluations.
  const bool offline = options.offline;
  const char* unit = offline ? "updates" : "env steps";
  double last_success = 0;
  auto status_of = [&](double recent) {
    if (offline) return std::string("updates");
    char status[64];
    std::snprintf(status, sizeof(status), "recent success %.2f", recent);
    return std::string(status);
  };
  options.on_step = [&](int64_t steps, double recent) {
    last_success = recent;
    progress.Update(steps, status_of(recent));
  };
  options.on_eval = [&](const nlohmann::json& line) {
    char text[200];
    std::snprintf(text, sizeof(text),
                  "\n%s: %lld %s: success train %.3f, held-out %.3f (relation %.3f), held-out phrasings %.3f, mean Q %.3f",
                  label.c_str(), static_cast<long long>(line[offline ? "updates" : "env_steps"].get<int64_t>()), unit,
                  line["success_train"].get<double>(), line["success_heldout"].get<double>(),
                  line["success_heldout_by_kind"].value("relation", 0.0),
                  line["success_heldout_phrasings"].get<double>(), line["mean_q"].get<double>());
    std::cerr << text << "\n";
  };
  options.on_message = [&](const std::string& message) { std::cerr << label << ": " << message << "\n"; };
  const nlohmann::json last = Train(options);
  progress.Finish(status_of(last_success), last.value(offline ? "updates" : "env_steps", options.steps));
  return last;
}

namespace {

// A generator directory named relative to the working directory or, failing that, to the
// project's root (the executable is ROOT/build/higher), so the shipped one is found from anywhere.
std::string ResolveGeneratorDir(const std::string& path) {
  if (std::filesystem::exists(path + "/generator.json")) return path;
  std::error_code error;
  const std::filesystem::path root = std::filesystem::read_symlink("/proc/self/exe", error).parent_path().parent_path();
  if (!error && std::filesystem::path(path).is_relative() && std::filesystem::exists(root / path / "generator.json")) {
    return (root / path).string();
  }
  throw std::runtime_error("generator.start_from: " + path + ": no generator directory there (looked in the working directory" +
                           (error ? std::string(")") : " and in " + root.string() + ")") +
                           "; --set generator.start_from= starts from scratch");
}

}  // namespace

// The config's sections in fresh TrainOptions. With --relabel higher, the generator's source,
// started from `pretrained` or else from generator.start_from (empty: from scratch).
TrainOptions OptionsFromConfig(const ProjectConfig& config, RelabelKind relabel, const std::string& pretrained) {
  TrainOptions options;
  options.env = config.env;
  options.agent = config.agent;
  options.tokenizer = config.tokenizer;
  options.relabel = relabel;
  GeneratorConfig generator = config.generator;
  std::string network_bytes, tokenizer_bytes;
  std::shared_ptr<const PairSet> rehearsal;  // the pretrained generator's pairs.bin
  const std::string start_from = pretrained.empty() ? generator.start_from : pretrained;
  if (relabel == RelabelKind::kHigher && !start_from.empty()) {
    const std::string dir_path = ResolveGeneratorDir(start_from);
    // (Of any block counts: the generator's weights hold for every count.)
    const GeneratorDir dir = LoadGeneratorDir(dir_path);
    // The network's shape is the pretrained one's; the schedule and the relabelling are the run's.
    CopyNetworkShape(dir.config, &generator);
    generator.start_from = start_from;
    network_bytes = dir.network_bytes;
    tokenizer_bytes = dir.tokenizer_bytes;
    if (!dir.pairs_bytes.empty()) {
      rehearsal = std::make_shared<const PairSet>(PairsOfDir(dir, config.tokenizer.max_length, dir_path + "/pairs.bin"));
    }
    options.extra_config["generator_dir"] = dir_path;
  } else {
    generator.start_from = "";
  }
  options.extra_config["generator"] = GeneratorConfigToJson(generator);
  const std::vector<int> block_counts = MixedBlocks(config.env) ? config.env.block_counts : std::vector<int>{};
  options.make_learned_source = [generator, network_bytes, tokenizer_bytes, rehearsal, block_counts](
                                    const Tokenizer& tokenizer, const ReplayBuffer& replay, uint64_t seed) {
    auto source = std::make_unique<HigherRelabel>(generator, tokenizer, replay, seed, block_counts);
    if (!network_bytes.empty()) {
      if (tokenizer_bytes != tokenizer.bytes()) {
        throw std::runtime_error(generator.start_from + ": its tokenizer differs from the run's (train both with this config)");
      }
      try {
        source->LoadGenerator(network_bytes);
      } catch (const std::runtime_error& e) {
        throw std::runtime_error(generator.start_from + "/generator.bin: " + e.what());
      }
      if (rehearsal != nullptr) source->SetRehearsalPairs(*rehearsal);
    }
    return std::unique_ptr<RelabelSource>(std::move(source));
  };
  return options;
}

namespace {

// A whole number from an option or an environment variable; false when it is none.
bool ParseCount(const std::string& text, int* value) {
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), *value);
  return error == std::errc() && end == text.data() + text.size();
}

// This process's place in a data-parallel run, from --rank, --world-size and --master or else
// torchrun's environment variables; none for one process. Bad values are refused (exit 2)
// before anything trains.
std::optional<RankOptions> RankOptionsOf(const TrainCommandOptions& command) {
  RankOptions ranks;
  ranks.rank = command.rank;
  ranks.world_size = command.world_size;
  std::string master = command.master;
  auto from_environment = [](const char* name, int* value) {
    const char* text = std::getenv(name);
    if (text == nullptr) return;
    if (!ParseCount(text, value)) throw CLI::ValidationError(name, "expected a whole number, got " + Quoted(text));
  };
  if (ranks.rank < 0) from_environment("RANK", &ranks.rank);
  if (ranks.world_size == 0) {
    from_environment("WORLD_SIZE", &ranks.world_size);
    // The bounds --world-size has (#37: WORLD_SIZE=0 trained as one process).
    if (std::getenv("WORLD_SIZE") != nullptr && (ranks.world_size < 1 || ranks.world_size > 1024)) {
      throw CLI::ValidationError("WORLD_SIZE", "expected 1 to 1024, got " + Quoted(std::getenv("WORLD_SIZE")));
    }
  }
  if (master.empty() && std::getenv("MASTER_ADDR") != nullptr) {
    master = std::string(std::getenv("MASTER_ADDR")) + ":" + (std::getenv("MASTER_PORT") ? std::getenv("MASTER_PORT") : "29500");
  }
  if (ranks.world_size <= 1 && ranks.rank <= 0) return std::nullopt;
  if (ranks.world_size < 1) throw CLI::ValidationError("--rank", "needs --world-size (or WORLD_SIZE)");
  if (ranks.rank < 0 || ranks.rank >= ranks.world_size) {
    throw CLI::ValidationError("--rank", "is " + std::to_string(ranks.rank) + ", expected 0 to " +
                                             std::to_string(ranks.world_size - 1) + " for --world-size " +
                                             std::to_string(ranks.world_size));
  }
  if (master.empty()) throw CLI::ValidationError("--master", "needs HOST:PORT of rank 0 (or MASTER_ADDR and MASTER_PORT)");
  if (!ParseMasterAddress(master, &ranks.master_host, &ranks.master_port)) {
    throw CLI::ValidationError("--master", "expected HOST:PORT with a port from 1 to 65535, got " + Quoted(master));
  }
  ranks.timeout_s = command.rank_timeout;
  return ranks;
}

}  // namespace

namespace {

// What a command trains with. On --resume, what it does not give again is the run's own (#37:
// a resume without --seed took the default seed, and without its --set the default eval
// schedule): the config from RUN/config.json unless --config is given (--set still applies on
// top), and the seed and relabel source from the checkpoint. A given --seed that differs is
// refused here; a given config value or source that differs, by the run's own checks.
struct TrainChoice {
  ProjectConfig config;
  std::string relabel;
  uint64_t seed = 0;
  bool offline = false;
  std::vector<std::pair<std::string, Goal>> instructions;  // empty: the grammar's goals
};
TrainChoice ChooseTraining(const TrainCommandOptions& command) {
  namespace fs = std::filesystem;
  TrainChoice choice{{}, command.relabel, command.seed, command.offline, {}};
  if (!command.instructions.empty()) choice.instructions = ReadInstructionFile(command.instructions);
  const std::string checkpoint = command.out + "/checkpoint.bin", config_path = command.out + "/config.json";
  if (command.resume && fs::exists(checkpoint)) {
    const nlohmann::json meta = nlohmann::json::parse(ReadCheckpointMeta(checkpoint), nullptr, false);
    if (meta.is_object() && meta.contains("seed")) {
      const uint64_t started = meta["seed"].get<uint64_t>();
      if (!command.seed_given) choice.seed = started;
      if (command.seed_given && command.seed != started) {
        throw CLI::ValidationError("--seed", "is " + std::to_string(command.seed) + " but " + command.out +
                                                 " was started with --seed " + std::to_string(started) +
                                                 "; drop --seed to continue it");
      }
    }
    if (meta.is_object() && !command.relabel_given) choice.relabel = meta.value("relabel", command.relabel);
    // The mode and the instructions it trains on: the run's, or refused when given otherwise.
    if (meta.is_object() && meta.contains("offline")) {
      const bool offline = meta["offline"].get<bool>();
      if (command.offline && !offline) {
        throw CLI::ValidationError("--offline", command.out + " was trained online; resume it without --offline");
      }
      choice.offline = offline;
    }
    if (meta.is_object() && meta.contains("instructions")) {
      const std::vector<std::string> trained_on = meta["instructions"].get<std::vector<std::string>>();
      std::vector<std::string> given;
      for (const auto& instruction : choice.instructions) given.push_back(instruction.first);
      if (command.instructions.empty()) {
        for (const std::string& text : trained_on) choice.instructions.emplace_back(text, Parse(text).goal);
      } else if (given != trained_on) {
        throw CLI::ValidationError("--instructions", command.instructions + " holds other instructions (" +
                                                         std::to_string(given.size()) + ") than " + command.out +
                                                         " was trained on (" + std::to_string(trained_on.size()) +
                                                         "); resume without --instructions to keep the run's");
      }
    }
  }
  if (command.resume && command.config.empty() && fs::exists(config_path)) {
    const nlohmann::json run = ReadJsonFile(config_path);
    nlohmann::json sections = nlohmann::json::object();
    for (const char* section : {"env", "agent", "tokenizer", "generator"}) {
      if (run.contains(section)) sections[section] = run[section];
    }
    choice.config = ProjectConfigFromJson(sections, config_path, command.overrides);
  } else {
    choice.config = LoadProjectConfig(command.config, command.overrides);
  }
  return choice;
}

// Trains as this process's rank of its group (or alone). A rank started by hand with
// --max-restarts returns to the rendezvous when a peer fails: it waits there, up to
// --rank-timeout, for the group to re-form, then resumes from rank 0's last checkpoint; a
// rendezvous that fails (the lost rank is not back yet) is retried after a back-off of 1, 2, 4 …
// seconds. Each attempt counts one of the K restarts.
nlohmann::json TrainInGroup(const TrainCommandOptions& command, TrainOptions* options, bool* speaks) {
  const std::optional<RankOptions> place = RankOptionsOf(command);
  const bool rank0 = !place || place->rank == 0;
  *speaks = rank0;  // rank 0 speaks for the group
  for (int restart = 0;; ++restart) {
    try {
      // The rendezvous, before anything trains.
      const std::unique_ptr<RankGroup> ranks = place ? std::make_unique<RankGroup>(*place) : nullptr;
      options->ranks = ranks.get();
      std::signal(SIGINT, RequestStop);
      std::signal(SIGTERM, RequestStop);
      nlohmann::json last = TrainWithProgress(*options, "train");
      std::signal(SIGINT, SIG_DFL);
      std::signal(SIGTERM, SIG_DFL);
      options->ranks = nullptr;
      return last;
    } catch (const RankError& error) {
      options->ranks = nullptr;
      std::signal(SIGINT, SIG_DFL);
      std::signal(SIGTERM, SIG_DFL);
      if (restart >= command.max_restarts || (rank0 && !std::filesystem::exists(command.out + "/checkpoint.bin"))) throw;
      const int back_off_s = 1 << std::min(restart, 5);
      WriteStderrLine("train: " + std::string(error.what()) + "; restart " + std::to_string(restart + 1) + " of " +
                      std::to_string(command.max_restarts) + " in " + std::to_string(back_off_s) +
                      " s: waiting for the group to re-form from the last checkpoint");
      std::this_thread::sleep_for(std::chrono::seconds(back_off_s));
      options->resume = true;
      options->restart_cause = RestartCause(restart + 1, command.max_restarts, error.what());
    }
  }
}

}  // namespace

int RunTrain(const TrainCommandOptions& command) {
  if (command.max_restarts > 0 && command.workers == 0 && command.rank < 0 && std::getenv("RANK") == nullptr) {
    throw CLI::ValidationError("--max-restarts", "restarts a group: needs --workers N, or --rank R of ranks started by hand");
  }
  if (command.workers > 0) return RunWorkers(command);
  const TrainChoice choice = ChooseTraining(command);
  TrainOptions options = OptionsFromConfig(choice.config, ParseRelabel(choice.relabel), command.generator);
  options.steps = command.steps;
  options.seed = choice.seed;
  options.out = command.out;
  options.resume = command.resume;
  const char* launched_as = std::getenv(kLaunchCommandVariable);
  options.command = launched_as != nullptr ? launched_as : ShellCommand(RememberedArguments());
  if (const char* cause = std::getenv(kRestartCauseVariable)) options.restart_cause = cause;
  options.instructions = choice.instructions;
  options.datasets = command.datasets;
  options.offline = choice.offline;
  options.from = command.from;
  options.stop = &g_stop_requested;
  bool speaks = true;
  const nlohmann::json last = TrainInGroup(command, &options, &speaks);
  if (last.value("interrupted", false)) {
    if (!speaks) return 130;
    const bool offline = options.offline;
    std::cerr << "\ntrain: interrupted at " << last[offline ? "updates" : "env_steps"] << (offline ? " updates" : " env steps")
              << "; checkpoint saved in " << command.out
              << "/checkpoint.bin (continue with --resume)\n";
    return 130;
  }
  if (!speaks) return 0;
  std::cout << "run in " << command.out << " (metrics.jsonl, checkpoint.bin, config.json, tokenizer.model)\n"
            << last.dump() << "\n";
  return 0;
}

void AddTrainCommand(CLI::App* app, int* exit_code) {
  const auto train = std::make_shared<TrainCommandOptions>();
  CLI::App* train_command = app->add_subcommand("train", "Train a language-conditioned agent with hindsight replay");
  AddConfig(train_command, &train->config);
  CLI::Option* relabel = train_command->add_option("--relabel", train->relabel, "Hindsight relabelling: none, oracle or higher")
                            ->check(CLI::IsMember({"none", "oracle", "higher"}));
  train_command->add_option("--steps", train->steps, "Environment steps (with --offline: updates, and agent.eval_every counts updates too)")->check(CLI::Range(int64_t{1}, int64_t{1000000000}));
  CLI::Option* seed = AddSeed(train_command, &train->seed, "Seed");
  train_command->add_option("--out", train->out, "Run directory")->required();
  train_command->add_flag("--resume", train->resume, "Continue the run in --out from its last checkpoint");
  train_command->add_option("--instructions", train->instructions, "Train on these instructions, one a line")
      ->check(CLI::ExistingFile);
  train_command->add_option("--dataset", train->datasets, "Episode JSONL files for the replay buffer (comma-separated)")
      ->delimiter(',')
      ->check(CLI::ExistingFile);
  train_command->add_flag("--offline", train->offline, "Learn from the datasets alone (the env only evaluates)");
  train_command->add_option("--from", train->from,
                            "Start a new run from a trained agent's networks (a run directory, exported model or checkpoint), "
                            "e.g. online after --offline")
      ->check(CLI::ExistingPath)
      ->excludes(train_command->get_option("--resume"));
  AddOverrides(train_command, &train->overrides);
  train_command->add_option("--generator", train->generator,
                            "With --relabel higher: start from this generator directory instead of generator.start_from")
      ->check(CLI::ExistingDirectory);
  CLI::Option* workers = train_command->add_option("--workers", train->workers,
                                                   "Train data-parallel on N processes of this machine (docs/distributed.md)")
                             ->check(CLI::Range(1, 64))
                             ->default_str("");  // 0 is "not given": one process
  train_command->add_option("--rank", train->rank, "This process's rank in a group across machines (env RANK)")
      ->check(CLI::Range(0, 1023))  // a range CLI11 prints as it is (NonNegativeNumber printed a 300-digit bound)
      ->default_str("")  // -1 is "not given"
      ->excludes(workers);
  train_command->add_option("--world-size", train->world_size, "Ranks in the group (env WORLD_SIZE)")
      ->check(CLI::Range(1, 1024))
      ->default_str("")  // 0 is "not given"
      ->excludes(workers);
  train_command->add_option("--master", train->master, "HOST:PORT where rank 0 meets the others (env MASTER_ADDR, MASTER_PORT)")
      ->excludes(workers);
  train_command->add_option("--max-restarts", train->max_restarts,
                            "When a rank fails, restart the group from the last checkpoint, up to K times (with --workers; or, "
                            "on ranks started by hand, return to the rendezvous and wait for the group to re-form)")
      ->check(CLI::Range(0, 1000));
  train_command->add_option("--rank-timeout", train->rank_timeout,
                            "Seconds a rank waits for the others before it stops with an error")
      ->check(CLI::Range(1.0, 3600.0));
  train_command->callback([=] {
    train->seed_given = seed->count() > 0;
    train->relabel_given = relabel->count() > 0;
    *exit_code = RunTrain(*train);
  });
}

}  // namespace higher
