// higher train-generator | describe
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <random>

#include "agent/learner.h"
#include "agent/train.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/progress.h"
#include "envs/block_world.h"
#include "base/file_util.h"
#include "envs/language.h"
#include "instruction_gen/offline.h"

namespace higher {
namespace {

constexpr double kHeldOutShare = 0.1;  // of the data's pairs, when no --validation is given

// The tokenizer every run of this config trains from the grammar (runs and generators share it).
Tokenizer GrammarTokenizer(const ProjectConfig& config) { return Tokenizer::Train(GrammarCorpus(), config.tokenizer); }

// The training pairs of --data (the first --max-pairs) and the report's: --validation, or else
// every tenth pair of --data.
void ReadTrainingAndReportPairs(const GeneratorCommandOptions& command, const Tokenizer& tokenizer,
                                const std::vector<int>& block_counts, PairSet* train, PairSet* validation,
                                int* heldout_dropped) {
  *train = ReadPairs(command.data, tokenizer, block_counts, 0, heldout_dropped);
  if (!command.validation.empty()) {
    *validation = ReadPairs(command.validation, tokenizer, block_counts, 0, heldout_dropped);
  } else {
    PairSet kept(train->observation_size, train->token_length);
    const int every = static_cast<int>(std::lround(1 / kHeldOutShare));
    for (int i = 0; i < train->size(); ++i) (i % every == every - 1 ? *validation : kept).AddRow(*train, i);
    *train = std::move(kept);
  }
  if (command.max_pairs > 0 && train->size() > command.max_pairs) {
    PairSet first(train->observation_size, train->token_length);
    for (int i = 0; i < command.max_pairs; ++i) first.AddRow(*train, i);
    *train = std::move(first);
  }
}

}  // namespace

int RunTrainGenerator(const GeneratorCommandOptions& command) {
  UseOneComputeThread();
  const ProjectConfig config = LoadProjectConfig(command.config, command.overrides);
  // --out is checked before the training whose result it keeps: a probe file, created and
  // dropped uncommitted (issue #19: a bad --out was found only after training).
  std::error_code made;
  std::filesystem::create_directories(command.out, made);
  if (made) throw FileError(command.out + ": cannot make the --out directory (" + made.message() + ")");
  { const AtomicFile probe(command.out + "/generator.json"); }
  const Tokenizer tokenizer = GrammarTokenizer(config);
  int heldout_dropped = 0;
  PairSet train(ObservationSize(config.env.num_blocks), tokenizer.max_length()), validation = train;
  ReadTrainingAndReportPairs(command, tokenizer, BlockCounts(config.env), &train, &validation, &heldout_dropped);
  if (train.size() == 0) throw std::runtime_error("no training pairs in --data");
  if (command.epochs == 0 && command.from.empty()) throw std::runtime_error("--epochs 0 needs --from DIR (a report only)");

  GeneratorConfig generator_config = config.generator;
  std::string network_bytes;
  if (!command.from.empty()) {
    const GeneratorDir from = LoadGeneratorDir(command.from);
    if (from.tokenizer_bytes != tokenizer.bytes()) {
      throw std::runtime_error(command.from + ": its tokenizer differs from this config's");
    }
    CopyNetworkShape(from.config, &generator_config);
    network_bytes = from.network_bytes;
  }
  InstructionGenerator generator(generator_config, train.observation_size, tokenizer.vocab_size(), train.token_length,
                                 command.seed);
  if (!network_bytes.empty()) generator.Deserialize(network_bytes);
  generator.SetTokenizer(tokenizer);
  const auto start = std::chrono::steady_clock::now();
  if (command.epochs > 0) {
    Progress progress("train-generator", command.epochs);
    TrainGeneratorOffline(&generator, train, command.epochs, config.generator.batch_size, command.seed,
                          [&](int epoch, double loss) {
                            char status[48];
                            std::snprintf(status, sizeof(status), "loss %.3f", loss);
                            progress.Update(epoch, status);
                          });
    progress.Finish();
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const GeneratorReport report = EvaluateGenerator(generator, validation, tokenizer, config.env, command.beam);
  nlohmann::json out = report.ToJson();
  out["training_pairs"] = train.size();
  out["heldout_goal_records_dropped"] = heldout_dropped;
  out["epochs"] = command.epochs;
  out["train_s"] = seconds;
  // What online rehearsal draws from: every pair, or N spread evenly over them (a smaller
  // generator directory to ship).
  PairSet rehearsal(train.observation_size, train.token_length);
  const bool thinned = command.rehearsal_pairs > 0 && command.rehearsal_pairs < train.size();
  if (thinned) {
    for (int64_t i = 0; i < command.rehearsal_pairs; ++i) {
      rehearsal.AddRow(train, static_cast<int>(i * train.size() / command.rehearsal_pairs));
    }
  }
  out["rehearsal_pairs"] = thinned ? rehearsal.size() : train.size();
  SaveGeneratorDir(command.out, generator_config, config.env, tokenizer, generator, out, thinned ? &rehearsal : &train);
  if (command.json) {
    std::cout << out.dump() << "\n";
  } else {
    std::cout << "generator in " << command.out << " (generator.bin, tokenizer.model, generator.json)\n"
              << out.dump(2) << "\n";
  }
  return 0;
}

int RunDescribe(const DescribeOptions& command) {
  const ProjectConfig config = LoadProjectConfig(command.config, command.blocks);
  const OpenedGenerator opened = OpenGenerator(command.run, config.env.num_blocks, config.tokenizer.max_length);
  const Tokenizer& tokenizer = *opened.tokenizer;
  const InstructionGenerator& generator = *opened.network;
  const std::string& dir_path = opened.dir;
  auto model = std::make_shared<const WorldModel>(config.env);
  BlockWorld world(model, GoalSplit::kTrain);

  // A random-policy episode from the scene of the seed.
  std::vector<float> start(world.observation_size()), end(world.observation_size());
  world.Reset(command.seed, start.data());
  std::mt19937_64 rng(command.seed);
  StepResult step;
  for (int t = 0; t < config.env.max_steps; ++t) {
    world.Step(std::uniform_int_distribution<int>(0, world.num_actions() - 1)(rng), end.data(), &step);
  }
  const Descriptions d = generator.Beam(start.data(), end.data(), 1, command.top, command.top);
  WorldState from, to;
  DecodeObservation(start.data(), config.env.num_blocks, &from);
  DecodeObservation(end.data(), config.env.num_blocks, &to);
  const std::vector<Goal> achieved = world.oracle().Achieved(from, to);

  nlohmann::json out = {{"seed", command.seed}, {"generator", dir_path}, {"descriptions", nlohmann::json::array()},
                        {"oracle_achieved", nlohmann::json::array()}};
  for (int k = 0; k < d.per_row; ++k) {
    const std::string text = tokenizer.Decode(d.ids(0, k), d.count(0, k));
    const bool correct = JudgeDescription(world.oracle(), text, start.data(), end.data(), config.env.num_blocks).achieved;
    out["descriptions"].push_back({{"text", text}, {"probability", std::exp(d.log_prob(0, k))}, {"oracle_achieved", correct}});
  }
  for (const Goal& goal : achieved) out["oracle_achieved"].push_back(Describe(goal));
  if (command.json) {
    std::cout << out.dump() << "\n";
    return 0;
  }
  std::printf("scene %llu, %d random pushes\ngenerator's descriptions:\n", static_cast<unsigned long long>(command.seed),
              config.env.max_steps);
  for (const auto& description : out["descriptions"]) {
    std::printf("  %.3f  %-55s %s\n", description["probability"].get<double>(),
                description["text"].get<std::string>().c_str(),
                description["oracle_achieved"].get<bool>() ? "(achieved)" : "(not achieved)");
  }
  std::printf("oracle, achieved (true at the end, false at the start): %s\n",
              achieved.empty() ? "nothing" : "");
  for (const Goal& goal : achieved) std::printf("  %s\n", Describe(goal).c_str());
  return 0;
}

void AddGeneratorCommands(CLI::App* app, int* exit_code) {
  const auto generator = std::make_shared<GeneratorCommandOptions>();
  CLI::App* generator_command =
      app->add_subcommand("train-generator", "Train the instruction generator from pair or episode datasets");
  AddConfig(generator_command, &generator->config);
  AddOverrides(generator_command, &generator->overrides);
  generator_command->add_option("--data", generator->data, "Pair or episode JSONL files (comma-separated)")
      ->required()
      ->delimiter(',')
      ->check(CLI::ExistingFile);
  generator_command->add_option("--validation", generator->validation,
                                "Held-out JSONL files for the report (default: every tenth pair of --data)")
      ->delimiter(',')
      ->check(CLI::ExistingFile);
  generator_command->add_option("--rehearsal-pairs", generator->rehearsal_pairs,
                                "DIR/pairs.bin (online rehearsal) keeps N of the training pairs, evenly spread (default: all)")
      ->check(CLI::Range(1, 100000000));
  generator_command->add_option("--max-pairs", generator->max_pairs, "Train on the first N pairs only (default: all)")
      ->check(CLI::Range(0, 100000000));
  generator_command->add_option("--epochs", generator->epochs, "Passes over the pairs (0 with --from: report only)")
      ->check(CLI::Range(0, 100000));
  generator_command->add_option("--from", generator->from,
                                "Start from this generator directory (its network's shape replaces the config's)")
      ->check(CLI::ExistingDirectory);
  generator_command->add_option("--beam", generator->beam, "Report on the best of this many beams (1: greedy)")
      ->check(CLI::Range(1, 16));
  AddSeed(generator_command, &generator->seed, "Seed");
  generator_command->add_option("--out", generator->out, "Generator directory to write")->required();
  generator_command->add_flag("--json", generator->json, "Print the report as one-line JSON");
  generator_command->callback([=] { *exit_code = RunTrainGenerator(*generator); });

  const auto describe_options = std::make_shared<DescribeOptions>();
  CLI::App* describe_command = app->add_subcommand(
      "describe", "A random episode, the generator's best descriptions of it and the oracle's achieved goals");
  AddConfig(describe_command, &describe_options->config);
  AddBlocks(describe_command, &describe_options->blocks, kBlocksHelp);
  describe_command->add_option("--run", describe_options->run, "A run directory (with generator/) or a generator directory")
      ->required()
      ->check(CLI::ExistingDirectory);
  AddSeed(describe_command, &describe_options->seed, "Scene and policy seed");
  describe_command->add_option("--top", describe_options->top, "Descriptions shown (beam width)")->check(CLI::Range(1, 16));
  describe_command->add_flag("--json", describe_options->json, "Print JSON");
  describe_command->callback([=] { *exit_code = RunDescribe(*describe_options); });
}

}  // namespace higher
