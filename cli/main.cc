// higher: teach language-conditioned agents with hindsight. Parses the command line (CLI11)
// and dispatches to the commands in cli/*_commands.cc.
#include <iostream>

#include <CLI/CLI.hpp>

#include "cli/commands.h"
#include "base/file_util.h"
#include "base/json_fields.h"
#include "envs/render.h"
#include "base/text_util.h"

namespace {

// Every command that reads the world takes --config.
void AddConfig(CLI::App* command, std::string* path) {
  command->add_option("--config", *path, "Config JSON (default: built-in defaults, as configs/default.json)")
      ->check(CLI::ExistingFile);
}

// --set section.key=value, repeatable: config values on top of --config.
void AddOverrides(CLI::App* command, std::vector<std::string>* overrides) {
  command->add_option("--set", *overrides, "Override a config value: section.key=value (repeatable)");
}

// For a word where a command was expected ("higher frobnicate", "higher bench frob"): that word
// and the commands known there, instead of CLI11's "A subcommand is required". Empty when the
// parse failed otherwise.
std::string UnknownCommandMessage(CLI::App& app) {
  CLI::App* at = &app;
  for (std::vector<CLI::App*> used = at->get_subcommands(); !used.empty(); used = at->get_subcommands()) {
    at = used.front();
  }
  const std::vector<CLI::App*> known = at->get_subcommands([](CLI::App*) { return true; });
  const std::vector<std::string> rest = at->remaining();
  if (known.empty() || rest.empty() || rest.front().rfind("-", 0) == 0) return "";
  std::string names;
  for (const CLI::App* command : known) names += (names.empty() ? "" : ", ") + command->get_name();
  const std::string where = at == &app ? "" : at->get_name() + " ";
  return "unknown command " + higher::Quoted(where + rest.front()) + " (known: " + names + ")";
}

// Seeds as written: CLI11 alone read "-1" as 2^64 - 1 and clamped "1e23".
const CLI::Validator& SeedText() {
  static const CLI::Validator validator(
      [](std::string& text) {
        uint64_t seed = 0;
        return higher::ParseSeed(text, &seed) ? std::string()
                                              : "expected a whole number from 0 to 2^64 - 1, got " + higher::Quoted(text);
      },
      "SEED");
  return validator;
}

// A --seed option: every command's seed goes through SeedText.
CLI::Option* AddSeed(CLI::App* command, uint64_t* seed, const std::string& description) {
  return command->add_option("--seed", *seed, description)->check(SeedText());
}

}  // namespace

int main(int argc, char** argv) {
  using namespace higher;
  CLI::App app{"higher: language-conditioned agents trained with hindsight (HIGhER) in a MuJoCo block world"};
  app.require_subcommand(1);
  int exit_code = 0;

  SceneOptions scene;
  CLI::App* scene_command = app.add_subcommand("scene", "Describe the block world's model; --xml prints its MJCF");
  AddConfig(scene_command, &scene.config);
  scene_command->add_flag("--xml", scene.xml, "Print the generated MJCF (open it in MuJoCo's simulate)");
  scene_command->callback([&] { exit_code = RunScene(scene); });

  RenderOptions render;
  CLI::App* render_command = app.add_subcommand("render", "Render a scene headless to a PNG");
  AddConfig(render_command, &render.config);
  AddSeed(render_command, &render.seed, "Scene seed")->required();
  render_command->add_option("--out", render.out, "Output PNG path")->required();
  render_command->add_option("--instruction", render.instruction,
                             "Text drawn over the scene (default: the scene's sampled task)");
  render_command->add_option("--width", render.width, "Image width")->check(CLI::Range(16, 1280));
  render_command->add_option("--height", render.height, "Image height")->check(CLI::Range(16, 960));
  render_command->callback([&] { exit_code = RunRender(render); });

  OracleOptions oracle;
  CLI::App* oracle_command = app.add_subcommand("oracle", "Ask the oracle about a scene");
  oracle_command->require_subcommand(1);
  CLI::App* describe = oracle_command->add_subcommand("describe", "List every true statement of a scene");
  AddConfig(describe, &oracle.config);
  AddSeed(describe, &oracle.seed, "Scene seed")->required();
  describe->add_flag("--json", oracle.json, "Print JSON");
  describe->callback([&] { exit_code = RunOracleDescribe(oracle); });
  CLI::App* check = oracle_command->add_subcommand(
      "check", "Whether an instruction holds in a scene (exit 0 true, 1 false, 2 unparseable)");
  AddConfig(check, &oracle.config);
  AddSeed(check, &oracle.seed, "Scene seed")->required();
  check->add_option("instruction", oracle.instruction, "e.g. \"push the red block left of the blue block\"")
      ->required();
  check->callback([&] { exit_code = RunOracleCheck(oracle); });

  BenchOptions bench;
  CLI::App* bench_command = app.add_subcommand("bench", "Benchmarks that print JSON");
  bench_command->require_subcommand(1);
  CLI::App* random = bench_command->add_subcommand(
      "random", "Success of a uniformly random policy per goal kind (the difficulty guard)");
  AddConfig(random, &bench.config);
  random->add_option("--episodes", bench.episodes, "Episodes per goal kind")->check(CLI::Range(2, 10000000));
  AddSeed(random, &bench.seed, "Seed");
  random->add_flag("--json", bench.json, "One-line JSON");
  random->callback([&] { exit_code = RunBenchRandom(bench); });
  CLI::App* env = bench_command->add_subcommand("env", "Environment throughput against a bare mj_step loop");
  AddConfig(env, &bench.config);
  env->add_option("--seconds", bench.seconds, "Seconds per measured round")->check(CLI::Range(0.05, 600.0));
  env->add_option("--rounds", bench.rounds, "Alternating rounds (medians are reported)")->check(CLI::Range(1, 1000));
  AddSeed(env, &bench.seed, "Seed");
  env->add_flag("--json", bench.json, "One-line JSON");
  env->callback([&] { exit_code = RunBenchEnv(bench); });

  TokenizerOptions tokenizer;
  CLI::App* tokenizer_command = app.add_subcommand("tokenizer", "Train and inspect SentencePiece tokenizers");
  tokenizer_command->require_subcommand(1);
  CLI::App* train_tokenizer = tokenizer_command->add_subcommand("train", "Train a tokenizer model");
  auto* corpus = train_tokenizer->add_option("--corpus", tokenizer.corpus, "Text file, one sentence a line")
                     ->check(CLI::ExistingFile);
  auto* grammar = train_tokenizer->add_flag("--from-grammar", tokenizer.from_grammar,
                                            "Train on every training phrasing of every goal");
  corpus->excludes(grammar);
  train_tokenizer->add_option("--vocab", tokenizer.vocab_size, "Vocabulary size (an upper bound)")
      ->check(CLI::Range(8, 100000));
  train_tokenizer->add_option("--model-type", tokenizer.model_type, "SentencePiece model type")
      ->check(CLI::IsMember({"bpe", "unigram", "word", "char"}));
  train_tokenizer->add_option("--out", tokenizer.out, "Model file to write")->required();
  train_tokenizer->callback([&] {
    if (tokenizer.corpus.empty() && !tokenizer.from_grammar) {
      throw CLI::ValidationError("tokenizer train", "give --corpus FILE or --from-grammar");
    }
    exit_code = RunTokenizerTrain(tokenizer);
  });
  CLI::App* encode = tokenizer_command->add_subcommand("encode", "Print the pieces and ids of a text");
  encode->add_option("model", tokenizer.model, "Tokenizer model file")->required()->check(CLI::ExistingFile);
  encode->add_option("text", tokenizer.text, "Text to encode")->required();
  encode->add_option("--max-length", tokenizer.max_length, "Ids per instruction, BOS and EOS included")
      ->check(CLI::Range(3, 512));
  encode->callback([&] { exit_code = RunTokenizerEncode(tokenizer); });

  DataOptions data;
  CLI::App* data_command = app.add_subcommand("data", "Make and check instruction datasets (JSONL)");
  data_command->require_subcommand(1);
  CLI::App* generate = data_command->add_subcommand("generate", "Roll out a policy and write oracle-labelled records");
  AddConfig(generate, &data.config);
  generate->add_option("--episodes", data.episodes, "Episodes to roll out")->check(CLI::Range(1, 100000000));
  generate->add_option("--policy", data.policy, "random or expert")->check(CLI::IsMember({"random", "expert"}));
  AddSeed(generate, &data.seed, "Seed");
  generate->add_option("--split", data.split, "Goals: train or heldout")->check(CLI::IsMember({"train", "heldout"}));
  generate->add_option("--phrasing", data.phrasing, "Phrasings: train or heldout")
      ->check(CLI::IsMember({"train", "heldout"}));
  generate->add_option("--out", data.out, "JSONL file to write")->required();
  generate->add_flag("--pairs", data.pairs, "Write pair records (start, end, instruction) instead of episodes");
  generate->add_option("--prefer", data.prefer,
                       "With --pairs: goal kinds to describe first, in order (e.g. relation,near)")
      ->delimiter(',')
      ->check(CLI::IsMember({"relation", "region", "near"}));
  generate->add_flag("--spans", data.spans,
                     "With --pairs: each pair from a random span of its episode (a state and a later one), not start to end");
  generate->add_flag("--named-states", data.named_states, "Write states as named objects instead of vectors");
  generate->add_flag("--json", data.json, "Print the summary as JSON");
  generate->callback([&] { exit_code = RunDataGenerate(data); });
  CLI::App* check_data = data_command->add_subcommand("check", "Validate every line and print statistics");
  check_data->add_option("file", data.file, "JSONL dataset")->required()->check(CLI::ExistingFile);
  check_data->add_flag("--skip-bad", data.skip_bad, "Count and report bad lines instead of stopping at the first");
  check_data->add_flag("--json", data.json, "Print JSON");
  check_data->callback([&] { exit_code = RunDataCheck(data); });

  TrainCommandOptions train;
  CLI::App* train_command = app.add_subcommand("train", "Train a language-conditioned agent with hindsight replay");
  AddConfig(train_command, &train.config);
  train_command->add_option("--relabel", train.relabel, "Hindsight relabelling: none, oracle or higher")
      ->check(CLI::IsMember({"none", "oracle", "higher"}));
  train_command->add_option("--steps", train.steps, "Environment steps")->check(CLI::Range(int64_t{1}, int64_t{1000000000}));
  AddSeed(train_command, &train.seed, "Seed");
  train_command->add_option("--out", train.out, "Run directory")->required();
  train_command->add_flag("--resume", train.resume, "Continue the run in --out from its last checkpoint");
  train_command->add_option("--instructions", train.instructions, "Train on these instructions, one a line")
      ->check(CLI::ExistingFile);
  train_command->add_option("--dataset", train.datasets, "Episode JSONL files for the replay buffer (comma-separated)")
      ->delimiter(',')
      ->check(CLI::ExistingFile);
  train_command->add_flag("--offline", train.offline, "Learn from the datasets alone (the env only evaluates)");
  AddOverrides(train_command, &train.overrides);
  train_command->add_option("--generator", train.generator,
                            "With --relabel higher: start from this generator directory instead of generator.start_from")
      ->check(CLI::ExistingDirectory);
  train_command->callback([&] { exit_code = RunTrain(train); });

  BenchLearnOptions learn;
  BenchAllOptions all;
  CLI::App* all_command = bench_command->add_subcommand(
      "all", "Throughput of each part against its raw limit, and of training serial and with the actor thread");
  AddConfig(all_command, &all.config);
  AddOverrides(all_command, &all.overrides);
  all_command->add_option("--seconds", all.seconds, "Seconds per round of the env loops")->check(CLI::Range(0.05, 600.0));
  all_command->add_option("--rounds", all.rounds, "Alternating rounds (medians are reported)")->check(CLI::Range(1, 1000));
  all_command->add_option("--train-steps", all.train_steps, "End to end: env steps per training run")
      ->check(CLI::Range(int64_t{100}, int64_t{100000000}));
  all_command->add_option("--train-rounds", all.train_rounds, "End to end: runs per mode")->check(CLI::Range(1, 100));
  AddSeed(all_command, &all.seed, "Seed");
  all_command->add_flag("--json", all.json, "One-line JSON");
  all_command->callback([&] { exit_code = RunBenchAll(all); });

  CLI::App* learn_command = bench_command->add_subcommand(
      "learn", "Oracle hindsight against no relabelling, same seed and budget (long: minutes)");
  AddConfig(learn_command, &learn.config);
  learn_command->add_option("--steps", learn.steps, "Environment steps per run")->check(CLI::Range(int64_t{100}, int64_t{100000000}));
  AddSeed(learn_command, &learn.seed, "Seed");
  learn_command->add_option("--out", learn.out, "Folder for the two runs");
  learn_command->add_flag("--json", learn.json, "One-line JSON");
  learn_command->callback([&] { exit_code = RunBenchLearn(learn); });

  GeneratorCommandOptions generator;
  CLI::App* generator_command =
      app.add_subcommand("train-generator", "Train the instruction generator from pair or episode datasets");
  AddConfig(generator_command, &generator.config);
  AddOverrides(generator_command, &generator.overrides);
  generator_command->add_option("--data", generator.data, "Pair or episode JSONL files (comma-separated)")
      ->required()
      ->delimiter(',')
      ->check(CLI::ExistingFile);
  generator_command->add_option("--validation", generator.validation,
                                "Held-out JSONL files for the report (default: every tenth pair of --data)")
      ->delimiter(',')
      ->check(CLI::ExistingFile);
  generator_command->add_option("--rehearsal-pairs", generator.rehearsal_pairs,
                                "DIR/pairs.bin (online rehearsal) keeps N of the training pairs, evenly spread (default: all)")
      ->check(CLI::Range(1, 100000000));
  generator_command->add_option("--max-pairs", generator.max_pairs, "Train on the first N pairs only")
      ->check(CLI::Range(0, 100000000));
  generator_command->add_option("--epochs", generator.epochs, "Passes over the pairs (0 with --from: report only)")
      ->check(CLI::Range(0, 100000));
  generator_command->add_option("--from", generator.from,
                                "Start from this generator directory (its network's shape replaces the config's)")
      ->check(CLI::ExistingDirectory);
  generator_command->add_option("--beam", generator.beam, "Report on the best of this many beams (1: greedy)")
      ->check(CLI::Range(1, 16));
  AddSeed(generator_command, &generator.seed, "Seed");
  generator_command->add_option("--out", generator.out, "Generator directory to write")->required();
  generator_command->add_flag("--json", generator.json, "Print the report as one-line JSON");
  generator_command->callback([&] { exit_code = RunTrainGenerator(generator); });

  DescribeOptions describe_options;
  CLI::App* describe_command = app.add_subcommand(
      "describe", "A random episode, the generator's best descriptions of it and the oracle's achieved goals");
  AddConfig(describe_command, &describe_options.config);
  describe_command->add_option("--run", describe_options.run, "A run directory (with generator/) or a generator directory")
      ->required()
      ->check(CLI::ExistingDirectory);
  AddSeed(describe_command, &describe_options.seed, "Scene and policy seed");
  describe_command->add_option("--top", describe_options.top, "Descriptions shown (beam width)")->check(CLI::Range(1, 16));
  describe_command->add_flag("--json", describe_options.json, "Print JSON");
  describe_command->callback([&] { exit_code = RunDescribe(describe_options); });

  BenchCompareOptions compare;
  CLI::App* compare_command = bench_command->add_subcommand(
      "compare", "Relabel sources and HIGhER variants over seeds at one budget (long); writes OUT/compare.json");
  AddConfig(compare_command, &compare.config);
  AddOverrides(compare_command, &compare.overrides);
  compare_command->add_option("--steps", compare.steps, "Environment steps per run")
      ->check(CLI::Range(int64_t{100}, int64_t{100000000}));
  compare_command->add_option("--seeds", compare.seeds, "Seeds (comma-separated)")->check(SeedText())->delimiter(',');
  compare_command->add_option("--variants", compare.variants,
                              BenchCompareVariantNames() + " (comma-separated)")
      ->delimiter(',');
  compare_command->add_option("--generator", compare.generator, "Start the higher variants from this generator directory instead of generator.start_from")
      ->check(CLI::ExistingDirectory);
  compare_command->add_option("--out", compare.out, "Folder of the runs and compare.json");
  compare_command->add_option("--report", compare.report, "Where the JSON report goes (default: OUT/compare.json)");
  compare_command->add_flag("--json", compare.json, "One-line JSON");
  compare_command->callback([&] { exit_code = RunBenchCompare(compare); });

  AgentRunOptions run_options;
  CLI::App* run_command = app.add_subcommand("run", "Give a trained agent a text instruction and watch it act");
  run_command->add_option("--run", run_options.run, "A run directory, a model directory (models/default) or a checkpoint")
      ->required()
      ->check(CLI::ExistingPath);
  run_command->add_option("instruction", run_options.instruction, "The instruction, in quotes")->required();
  AddSeed(run_command, &run_options.seed, "First scene tried (scenes where the instruction holds are skipped)");
  run_command->add_option("--max-steps", run_options.max_steps, "Pushes allowed (default: the run's env.max_steps)")
      ->check(CLI::Range(1, 1000));
  run_command->add_option("--render", run_options.render, "Write the episode as a GIF");
  run_command->add_flag("--json", run_options.json, "Print the steps and verdict as JSON");
  run_command->callback([&] { exit_code = RunAgentCommand(run_options); });

  ShellOptions shell_options;
  CLI::App* shell_command = app.add_subcommand("shell", "An interactive session with a trained agent in one scene (reads stdin)");
  shell_command->add_option("--run", shell_options.run, "A run or model directory, or a checkpoint")
      ->required()
      ->check(CLI::ExistingPath);
  AddSeed(shell_command, &shell_options.seed, "The first scene");
  shell_command->callback([&] { exit_code = RunShell(shell_options); });

  EvalOptions eval_options;
  CLI::App* eval_command = app.add_subcommand("eval", "Greedy success of a trained agent with Wilson 95% intervals; writes eval.json and eval.md");
  eval_command->add_option("--run", eval_options.run, "A run or model directory, or a checkpoint")
      ->required()
      ->check(CLI::ExistingPath);
  eval_command->add_option("--episodes", eval_options.episodes, "Episodes per split")->check(CLI::Range(1, 1000000));
  eval_command->add_option("--split", eval_options.split, "train, heldout-goals, heldout-phrasings or all")
      ->check(CLI::IsMember({"train", "heldout-goals", "heldout-phrasings", "all"}));
  eval_command->add_option("--instructions", eval_options.instructions, "Evaluate these instruction lines instead")
      ->check(CLI::ExistingFile);
  eval_command->add_option("--out", eval_options.out, "Folder for eval.json and eval.md (default: the run's)");
  eval_command->add_option("--render-failures", eval_options.render_failures, "Folder for GIFs of failed episodes");
  eval_command->add_option("--max-failures", eval_options.max_failures, "At most this many failure GIFs")
      ->check(CLI::Range(0, 10000));
  eval_command->add_flag("--json", eval_options.json, "Print the report as one line of JSON");
  eval_command->callback([&] { exit_code = RunEval(eval_options); });

  ExportOptions export_options;
  CLI::App* export_command = app.add_subcommand("export", "Write a run's agent without its replay buffer (a model to ship)");
  export_command->add_option("--run", export_options.run, "A run directory")->required()->check(CLI::ExistingDirectory);
  export_command->add_option("--out", export_options.out, "The model directory (agent.bin, config, metrics, generator/)")
      ->required();
  export_command->callback([&] { exit_code = RunExport(export_options); });

  CompareRunsOptions compare_runs;
  CLI::App* compare_runs_command = app.add_subcommand("compare", "Runs side by side: final and best success, env steps, wall time");
  compare_runs_command->add_option("runs", compare_runs.runs, "Run directories")->required()->check(CLI::ExistingDirectory);
  compare_runs_command->add_option("--metric", compare_runs.metric, "The figure compared, a dotted path into metrics.jsonl");
  compare_runs_command->add_flag("--json", compare_runs.json, "Print JSON");
  compare_runs_command->callback([&] { exit_code = RunCompareRuns(compare_runs); });

  PlotOptions plot_options;
  CLI::App* plot_command = app.add_subcommand(
      "plot", "Success against env steps as a PNG (gnuplot): one curve per config, mean and min-max band over seeds");
  plot_command->add_option("runs", plot_options.runs, "Run directories")->required()->check(CLI::ExistingDirectory);
  plot_command->add_option("--out", plot_options.out, "The PNG written");
  plot_command->add_option("--metric", plot_options.metric, "The figure plotted, a dotted path into metrics.jsonl");
  plot_command->add_option("--title", plot_options.title, "Plot title (default: the metric)");
  plot_command->callback([&] { exit_code = RunPlot(plot_options); });

  // Usage errors: one line and exit 2. Errors of the commands themselves: one line, exit 1
  // (oracle check's "false" is also 1, but prints its verdict on stdout instead).
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    std::cout << app.help("", CLI::AppFormatMode::All);
    return 0;
  } catch (const CLI::ParseError& e) {
    const std::string unknown = UnknownCommandMessage(app);
    std::cerr << "higher: " << (unknown.empty() ? e.what() : unknown) << " (see --help)\n";
    return 2;
  } catch (const ConfigError& e) {
    std::cerr << "higher: config error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "higher: error: " << e.what() << "\n";
    return 1;
  }
  return exit_code;
}
