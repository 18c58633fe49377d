// higher train | bench learn
#include <atomic>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include "agent/train.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/progress.h"
#include "instruction_gen/higher_relabel.h"
#include "base/file_util.h"
#include "instruction_gen/offline.h"

namespace higher {
namespace {

// Set by SIGINT / SIGTERM: training saves a checkpoint and returns at the next step.
std::atomic<bool> g_stop_requested{false};
extern "C" void RequestStop(int) { g_stop_requested.store(true); }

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
  options.on_message = [&](const std::string& message) { std::cerr << label << ": " << message << "\n"; };
  const nlohmann::json last = Train(options);
  char status[64];
  std::snprintf(status, sizeof(status), "recent success %.2f", last_success);
  progress.Finish(status);
  return last;
}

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

// The config's sections in fresh TrainOptions. With --relabel higher, the generator's source,
// started from `pretrained` or else from generator.start_from (empty: from scratch).
TrainOptions OptionsFromConfig(const ProjectConfig& config, RelabelKind relabel, const std::string& pretrained = "") {
  TrainOptions options;
  options.env = config.env;
  options.agent = config.agent;
  options.tokenizer = config.tokenizer;
  options.relabel = relabel;
  GeneratorConfig generator = config.generator;
  std::string network_bytes, tokenizer_bytes, pairs_bytes;
  const std::string start_from = pretrained.empty() ? generator.start_from : pretrained;
  if (relabel == RelabelKind::kHigher && !start_from.empty()) {
    const std::string dir_path = ResolveGeneratorDir(start_from);
    const GeneratorDir dir = LoadGeneratorDir(dir_path);
    if (dir.num_blocks != config.env.num_blocks) {
      throw std::runtime_error(pretrained + ": the generator was trained for " + std::to_string(dir.num_blocks) +
                               " blocks, the config has " + std::to_string(config.env.num_blocks));
    }
    // The network's shape is the pretrained one's; the schedule and the relabelling are the run's.
    CopyNetworkShape(dir.config, &generator);
    generator.start_from = start_from;
    network_bytes = dir.network_bytes;
    tokenizer_bytes = dir.tokenizer_bytes;
    pairs_bytes = dir.pairs_bytes;
    options.extra_config["generator_dir"] = dir_path;
  } else {
    generator.start_from = "";
  }
  options.extra_config["generator"] = GeneratorConfigToJson(generator);
  options.make_learned_source = [generator, network_bytes, tokenizer_bytes, pairs_bytes](
                                    const Tokenizer& tokenizer, const ReplayBuffer& replay, uint64_t seed) {
    auto source = std::make_unique<HigherRelabel>(generator, tokenizer, replay, seed);
    if (!network_bytes.empty()) {
      if (tokenizer_bytes != tokenizer.bytes()) {
        throw std::runtime_error(generator.start_from + ": its tokenizer differs from the run's (train both with this config)");
      }
      source->LoadGenerator(network_bytes);
      if (!pairs_bytes.empty()) {
        source->SetRehearsalPairs(PairsFromBytes(pairs_bytes, replay.observation_size(), replay.token_length(),
                                                 generator.start_from + "/pairs.bin"));
      }
    }
    return std::unique_ptr<RelabelSource>(std::move(source));
  };
  return options;
}

}  // namespace

int RunTrain(const TrainCommandOptions& command) {
  TrainOptions options =
      OptionsFromConfig(LoadProjectConfig(command.config, command.overrides), ParseRelabel(command.relabel), command.generator);
  options.steps = command.steps;
  options.seed = command.seed;
  options.out = command.out;
  options.resume = command.resume;
  if (!command.instructions.empty()) options.instructions = ReadInstructionFile(command.instructions);
  options.datasets = command.datasets;
  options.offline = command.offline;
  options.stop = &g_stop_requested;
  std::signal(SIGINT, RequestStop);
  std::signal(SIGTERM, RequestStop);
  const nlohmann::json last = TrainWithProgress(options, "train");
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (last.value("interrupted", false)) {
    std::cerr << "\ntrain: interrupted at " << last["env_steps"] << " env steps; checkpoint saved in " << command.out
              << "/checkpoint.bin (continue with --resume)\n";
    return 130;
  }
  std::cout << "run in " << command.out << " (metrics.jsonl, checkpoint.bin, config.json, tokenizer.model)\n"
            << last.dump() << "\n";
  return 0;
}

int RunBenchLearn(const BenchLearnOptions& command) {
  const ProjectConfig config = LoadProjectConfig(command.config);
  nlohmann::json out = {{"env_steps", command.steps}, {"seed", command.seed}};
  for (const char* relabel : {"oracle", "none"}) {
    TrainOptions options = OptionsFromConfig(config, ParseRelabel(relabel));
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

namespace {

// The variants bench compare knows: a relabel source and config overrides on top of --config.
// The `higher` ones start from generator.start_from (the shipped relation generator, or
// --generator DIR) unless they say otherwise.
struct Variant {
  RelabelKind relabel;
  std::vector<std::string> overrides;
};

const std::map<std::string, Variant>& Variants() {
  static const std::map<std::string, Variant> variants = {
      {"none", {RelabelKind::kNone, {}}},
      {"oracle", {RelabelKind::kOracle, {}}},
      {"higher", {RelabelKind::kHigher, {}}},
      // The HIGhER paper's pure variant: the generator learns from the agent's successes alone,
      // no dataset: what the dataset adds is the difference to `higher`.
      {"higher-scratch", {RelabelKind::kHigher, {"generator.start_from=\"\""}}},
      // Retrained on the agent's successes alone, without the dataset's pairs beside them.
      {"higher-no-rehearsal", {RelabelKind::kHigher, {"generator.rehearsal_share=0"}}},
      // The pretrained generator as it is: never retrained.
      {"higher-frozen", {RelabelKind::kHigher, {"generator.retrain_every=1000000000"}}},
      // The HIGhER paper's own recipe: from scratch, the final state, the argmax description,
      // nothing else.
      {"higher-plain",
       {RelabelKind::kHigher,
        {"generator.start_from=\"\"", "generator.label_states=\"final\"", "generator.candidates=\"argmax\"", "generator.min_probability=0",
         "generator.checker_abstain=false", "generator.checker_reward=false", "generator.balance_kinds=false",
         "generator.require_parse=false", "generator.consistent_reward=false", "generator.describe_from=\"episode_start\"",
         "generator.label_successes=false", "generator.balance_label_kinds=false", "generator.describe_nothing=false",
         "generator.paraphrase=false"}}},
      // Session 6's labelling: failures only, each state described from the episode's start.
      {"higher-episode-start",
       {RelabelKind::kHigher, {"generator.describe_from=\"episode_start\"", "generator.label_successes=false"}}},
      {"higher-failures-only", {RelabelKind::kHigher, {"generator.label_successes=false"}}},
      // A goal state described as "nothing achieved" gives way to a later state that was described.
      {"higher-redraw", {RelabelKind::kHigher, {"generator.redraw_goal_state=true"}}},
      {"higher-balance-labels", {RelabelKind::kHigher, {"generator.balance_label_kinds=true"}}},
      {"higher-sparse", {RelabelKind::kHigher, {"generator.consistent_reward=false"}}},
      // Each relabel in the one text the generator wrote (one phrasing per start state and goal).
      {"higher-one-text", {RelabelKind::kHigher, {"generator.paraphrase=false"}}},
      {"higher-any-text", {RelabelKind::kHigher, {"generator.require_parse=false"}}},
      {"higher-abstain", {RelabelKind::kHigher, {"generator.checker_abstain=true"}}},
      {"higher-reward", {RelabelKind::kHigher, {"generator.checker_reward=true"}}},
      {"higher-abstain-reward",
       {RelabelKind::kHigher, {"generator.checker_abstain=true", "generator.checker_reward=true"}}},
      {"higher-sample", {RelabelKind::kHigher, {"generator.candidates=\"sample\""}}},
      {"higher-balance", {RelabelKind::kHigher, {"generator.balance_kinds=true"}}},
      // One label per described state, the generator's best goal.
      {"higher-argmax", {RelabelKind::kHigher, {"generator.candidates=\"argmax\"", "generator.min_probability=0"}}},
  };
  return variants;
}

// Mean and the half-width of its 95% interval (Student's t) over the values.
std::pair<double, double> MeanInterval(const std::vector<double>& values) {
  const double n = static_cast<double>(values.size());
  if (values.empty()) return {0, 0};
  double mean = 0;
  for (double v : values) mean += v / n;
  if (values.size() < 2) return {mean, 0};
  double variance = 0;
  for (double v : values) variance += (v - mean) * (v - mean) / (n - 1);
  // t quantiles 0.975 for 1..9 degrees of freedom; the normal's beyond.
  static const double kT[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262};
  const double t = values.size() - 1 <= 9 ? kT[values.size() - 2] : 1.96;
  return {mean, t * std::sqrt(variance / n)};
}

}  // namespace

std::string BenchCompareVariantNames() {
  std::string names;
  for (const auto& [name, variant] : Variants()) names += (names.empty() ? "" : ", ") + name;
  return names;
}

int RunBenchCompare(const BenchCompareOptions& command) {
  for (const std::string& name : command.variants) {
    if (Variants().count(name) == 0) {
      throw std::runtime_error("bench compare: unknown variant \"" + name + "\" (known: " + BenchCompareVariantNames() + ")");
    }
  }
  nlohmann::json out = {{"env_steps", command.steps}, {"seeds", command.seeds}, {"variants", nlohmann::json::object()}};
  for (const std::string& name : command.variants) {
    const Variant& variant = Variants().at(name);
    std::vector<std::string> overrides = command.overrides;
    overrides.insert(overrides.end(), variant.overrides.begin(), variant.overrides.end());
    const ProjectConfig config = LoadProjectConfig(command.config, overrides);
    std::vector<double> relation, heldout, wall, first_relabel;
    nlohmann::json runs = nlohmann::json::array();
    std::map<std::string, std::pair<double, double>> precision_by_kind;  // kind -> (correct, labels)
    double correct_all = 0, labels_all = 0;
    for (uint64_t seed : command.seeds) {
      // Each (variant, seed) runs once: a finished run in --out is reused, so two processes
      // may share the work and a later call only gathers.
      const std::string run = command.out + "/" + name + "/seed" + std::to_string(seed);
      std::vector<nlohmann::json> lines = ReadMetricsLines(run);
      if (lines.empty() || lines.back()["env_steps"].get<int64_t>() < command.steps) {
        std::filesystem::remove_all(run);
        // --generator replaces the start the config gives, not a start from scratch.
        const bool from_scratch = config.generator.start_from.empty();
        TrainOptions options = OptionsFromConfig(config, variant.relabel, from_scratch ? "" : command.generator);
        options.steps = command.steps;
        options.seed = seed;
        options.out = run;
        TrainWithProgress(options, name + " seed " + std::to_string(seed));
        lines = ReadMetricsLines(run);
      }
      const nlohmann::json& last = lines.back();
      relation.push_back(last["success_heldout_by_kind"].value("relation", 0.0));
      heldout.push_back(last["success_heldout"].get<double>());
      wall.push_back(last["wall_s"].get<double>());
      first_relabel.push_back(last.value("first_relabel_env_steps", -1.0));
      // Precision pooled over the whole run (every evaluation window's labels).
      for (const nlohmann::json& line : lines) {
        if (!line.contains("generator_precision_by_kind")) continue;
        for (const auto& [kind, value] : line["generator_precision_by_kind"].items()) {
          const double labels = line["generator_labels_by_kind"].value(kind, 0.0);
          precision_by_kind[kind].first += value.get<double>() * labels;
          precision_by_kind[kind].second += labels;
          correct_all += value.get<double>() * labels;
          labels_all += labels;
        }
      }
      runs.push_back({{"seed", seed},
                      {"run", run},
                      {"success_heldout_relation", relation.back()},
                      {"success_heldout", heldout.back()},
                      {"wall_s", wall.back()},
                      {"first_relabel_env_steps", first_relabel.back()}});
    }
    const auto [relation_mean, relation_half] = MeanInterval(relation);
    const auto [heldout_mean, heldout_half] = MeanInterval(heldout);
    nlohmann::json entry = {
        {"success_heldout_relation", {{"mean", relation_mean}, {"ci95", {relation_mean - relation_half, relation_mean + relation_half}}}},
        {"success_heldout", {{"mean", heldout_mean}, {"ci95", {heldout_mean - heldout_half, heldout_mean + heldout_half}}}},
        {"wall_s", MeanInterval(wall).first},
        {"first_relabel_env_steps", MeanInterval(first_relabel).first},
        {"runs", runs}};
    if (labels_all > 0) {
      entry["relabel_precision"] = correct_all / labels_all;
      for (const auto& [kind, figures] : precision_by_kind) {
        entry["relabel_precision_by_kind"][kind] = {{"precision", figures.first / std::max(1.0, figures.second)},
                                                    {"labels", figures.second}};
      }
    }
    out["variants"][name] = entry;
  }
  // The headline: each variant's held-out relation success against oracle's.
  if (out["variants"].contains("oracle")) {
    const double oracle = out["variants"]["oracle"]["success_heldout_relation"]["mean"];
    for (auto& [name, entry] : out["variants"].items()) {
      entry["ratio_to_oracle"] = oracle > 0 ? entry["success_heldout_relation"]["mean"].get<double>() / oracle : 0.0;
    }
  }
  std::filesystem::create_directories(command.out);
  WriteFileAtomically(command.report.empty() ? command.out + "/compare.json" : command.report, out.dump(2) + "\n");
  std::cout << (command.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

}  // namespace higher
