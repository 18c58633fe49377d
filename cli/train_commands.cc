// higher train | bench learn
#include <filesystem>
#include <iostream>

#include "agent/train.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/progress.h"

namespace higher {
namespace {

RelabelKind ParseRelabel(const std::string& name) {
  if (name == "none") return RelabelKind::kNone;
  if (name == "higher") return RelabelKind::kHigher;
  return RelabelKind::kOracle;
}

// Trains with a progress bar; returns the last metrics line.
nlohmann::json TrainWithProgress(TrainOptions options, const std::string& label) {
  Progress progress(label, options.steps);
  double last_success = 0;
  options.on_step = [&](int64_t steps, double recent) {
    last_success = recent;
    char status[64];
    std::snprintf(status, sizeof(status), "recent success %.2f", recent);
    progress.Update(steps, status);
  };
  options.on_eval = [&](const nlohmann::json& line) {
    char text[200];
    std::snprintf(text, sizeof(text),
                  "\n%s: %lld env steps: success train %.3f, held-out %.3f (relation %.3f), held-out phrasings %.3f, mean Q %.3f",
                  label.c_str(), static_cast<long long>(line["env_steps"].get<int64_t>()),
                  line["success_train"].get<double>(), line["success_heldout"].get<double>(),
                  line["success_heldout_by_kind"].value("relation", 0.0),
                  line["success_heldout_phrasings"].get<double>(), line["mean_q"].get<double>());
    std::cerr << text << "\n";
  };
  const nlohmann::json last = Train(options);
  char status[64];
  std::snprintf(status, sizeof(status), "recent success %.2f", last_success);
  progress.Finish(status);
  return last;
}

// The config's sections in fresh TrainOptions.
TrainOptions OptionsFromConfig(const ProjectConfig& config) {
  TrainOptions options;
  options.env = config.env;
  options.agent = config.agent;
  options.tokenizer = config.tokenizer;
  return options;
}

}  // namespace

int RunTrain(const TrainCommandOptions& command) {
  TrainOptions options = OptionsFromConfig(LoadProjectConfig(command.config));
  options.relabel = ParseRelabel(command.relabel);
  options.steps = command.steps;
  options.seed = command.seed;
  options.out = command.out;
  options.resume = command.resume;
  if (!command.instructions.empty()) options.instructions = ReadInstructionFile(command.instructions);
  options.datasets = command.datasets;
  options.offline = command.offline;
  const nlohmann::json last = TrainWithProgress(options, "train");
  std::cout << "run in " << command.out << " (metrics.jsonl, checkpoint.bin, config.json, tokenizer.model)\n"
            << last.dump() << "\n";
  return 0;
}

int RunBenchLearn(const BenchLearnOptions& command) {
  const ProjectConfig config = LoadProjectConfig(command.config);
  nlohmann::json out = {{"env_steps", command.steps}, {"seed", command.seed}};
  for (const char* relabel : {"oracle", "none"}) {
    TrainOptions options = OptionsFromConfig(config);
    options.relabel = ParseRelabel(relabel);
    options.steps = command.steps;
    options.seed = command.seed;
    options.out = command.out + "/" + relabel;
    std::filesystem::remove_all(options.out);  // a benchmark starts afresh
    const nlohmann::json last = TrainWithProgress(options, relabel);
    out[relabel] = {{"success_heldout_relation", last["success_heldout_by_kind"].value("relation", 0.0)},
                    {"success_heldout", last["success_heldout"]},
                    {"success_heldout_phrasings", last["success_heldout_phrasings"]},
                    {"success_train", last["success_train"]},
                    {"success_train_by_kind", last["success_train_by_kind"]},
                    {"wall_s", last["wall_s"]},
                    {"updates", last["updates"]},
                    {"mean_q", last["mean_q"]},
                    {"run", options.out}};
  }
  std::cout << (command.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

}  // namespace higher
