// higher tokenizer train | encode, higher data generate | check
#include <algorithm>
#include <fstream>
#include <iostream>
#include <memory>

#include "cli/command_line.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/progress.h"
#include "data/dataset_tools.h"
#include "data/minari.h"
#include "base/file_util.h"
#include "envs/language.h"
#include "instruction_gen/label.h"
#include "tokenizer/tokenizer.h"

namespace higher {

int RunTokenizerTrain(const TokenizerOptions& options) {
  std::vector<std::string> sentences;
  if (options.from_grammar) {
    sentences = GrammarCorpus();
  } else {
    std::ifstream in(options.corpus);
    if (!in) throw std::runtime_error(options.corpus + ": cannot open corpus");
    std::string line;
    size_t length = 0;
    for (int number = 1; ReadLineBounded(in, kMaxInstructionLineBytes, &line, &length); ++number) {
      if (length > line.size()) {
        throw std::runtime_error(options.corpus + ":" + std::to_string(number) + ": a line of " +
                                 std::to_string(length) + " bytes (expected a sentence of at most " +
                                 std::to_string(kMaxInstructionLineBytes) + ")");
      }
      if (!NormalizeText(line).empty()) sentences.push_back(line);
    }
  }
  TokenizerConfig config;
  config.vocab_size = options.vocab_size;
  config.model_type = options.model_type;
  config.max_length = options.max_length;
  const Tokenizer tokenizer = Tokenizer::Train(sentences, config);
  tokenizer.Save(options.out);
  std::cout << "wrote " << options.out << ": " << tokenizer.vocab_size() << " pieces ("
            << config.model_type << "), trained on " << sentences.size() << " sentences, "
            << tokenizer.bytes().size() << " bytes\n";
  return 0;
}

int RunTokenizerEncode(const TokenizerOptions& options) {
  const Tokenizer tokenizer = Tokenizer::Load(options.model, options.max_length);
  std::cout << "pieces:";
  for (const std::string& piece : tokenizer.Pieces(options.text)) std::cout << " " << piece;
  std::vector<int32_t> ids(tokenizer.max_length());
  const int length = tokenizer.EncodePadded(options.text, ids.data());
  std::cout << "\nids:";
  for (int i = 0; i < length; ++i) std::cout << " " << ids[i];
  std::cout << "  (BOS " << kBosId << ", EOS " << kEosId << "; padded with " << kPadId << " to "
            << tokenizer.max_length() << ")\nunknown pieces: " << tokenizer.CountUnknown(options.text)
            << "\ndecoded: " << tokenizer.Decode(ids.data(), length) << "\n";
  return 0;
}

int RunDataGenerate(const DataOptions& options) {
  const EnvConfig config = LoadProjectConfig(options.config, options.blocks).env;
  GenerateOptions generate;
  generate.episodes = options.episodes;
  generate.policy = options.policy == "expert" ? DataPolicy::kExpert : DataPolicy::kRandom;
  generate.seed = options.seed;
  generate.split = options.split == "heldout" ? GoalSplit::kHeldout : GoalSplit::kTrain;
  generate.phrasing = options.phrasing == "heldout" ? PhrasingSplit::kHeldout : PhrasingSplit::kTrain;
  generate.pairs = options.pairs;
  generate.form = options.named_states ? StateForm::kNamed : StateForm::kVector;
  generate.spans = options.spans;
  generate.unlabelled = options.unlabelled;
  if (options.unlabelled && options.pairs) throw std::runtime_error("data generate: --unlabelled writes episodes, not --pairs");
  if (!options.prefer.empty() && !options.pairs) throw std::runtime_error("data generate: --prefer needs --pairs");
  if (options.spans && !options.pairs) throw std::runtime_error("data generate: --spans needs --pairs");
  for (const std::string& name : options.prefer) {
    for (int kind = 0; kind < kNumGoalKinds; ++kind) {
      if (name == GoalKindName(static_cast<GoalKind>(kind))) generate.prefer.push_back(static_cast<GoalKind>(kind));
    }
  }

  AtomicFile out(options.out);
  Progress progress("generate", options.episodes);
  const GenerateSummary summary =
      GenerateDataset(config, generate, &out, [&](int64_t done) { progress.Update(done); });
  progress.Finish();
  out.Commit();

  const nlohmann::json report = {
      {"out", options.out},
      {"policy", options.policy},
      {"episodes", summary.episodes},
      {"records", summary.records},
      {"success_rate", summary.episodes > 0 ? static_cast<double>(summary.successes) / summary.episodes : 0.0},
      {"episodes_per_s", summary.seconds > 0 ? summary.episodes / summary.seconds : 0.0},
      {"wall_s", summary.seconds},
  };
  if (options.json) {
    std::cout << report.dump() << "\n";
  } else {
    std::cout << "wrote " << summary.records << (options.pairs ? " pair" : " episode") << " records to "
              << options.out << " (" << options.policy << " policy, success rate "
              << report["success_rate"].get<double>() << ", " << report["episodes_per_s"].get<double>()
              << " episodes/s)\n";
  }
  return 0;
}

int RunDataCheck(const DataOptions& options) {
  const DatasetStats stats = CheckDataset(options.file, options.skip_bad);
  if (options.json) {
    std::cout << stats.ToJson().dump(2) << "\n";
  } else {
    std::cout << stats.ToText();
  }
  return stats.skipped > 0 ? 1 : 0;
}

namespace {

// Lines in a file (for a progress bar's total), read in blocks.
int64_t CountLines(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<char> block(1 << 20);
  int64_t lines = 0;
  while (in.read(block.data(), static_cast<std::streamsize>(block.size())) || in.gcount() > 0) {
    lines += std::count(block.begin(), block.begin() + in.gcount(), '\n');
  }
  return std::max<int64_t>(lines, 1);
}

}  // namespace

int RunDataLabel(const DataOptions& options) {
  const ProjectConfig config = LoadProjectConfig(options.config);
  const EnvConfig& env = config.env;
  const OpenedGenerator generator = OpenGenerator(options.generator, env.num_blocks, config.tokenizer.max_length);
  LabelOptions label;
  label.min_probability = options.min_probability;
  AtomicFile out(options.out);
  Progress progress("label", CountLines(options.file));
  const LabelSummary summary = LabelEpisodes(generator, env, options.file, label, &out, [&](int64_t done) { progress.Update(done); });
  progress.Finish();
  out.Commit();
  nlohmann::json report = summary.ToJson();
  report["out"] = options.out;
  report["generator"] = generator.dir;
  if (options.json) {
    std::cout << report.dump() << "\n";
  } else {
    std::cout << "wrote " << summary.episodes << " episodes to " << options.out << ", " << summary.labelled
              << " labelled by " << generator.dir << " (the oracle's verdict on the labels, for this report only):\n"
              << report["by_kind"].dump(2) << "\n";
  }
  return 0;
}

int RunDataExport(const DataOptions& options) {
  const MinariSummary summary = ExportMinari(options.file, options.minari, options.dataset_id);
  std::cout << "wrote " << summary.episodes << " episodes (" << summary.steps << " steps) to " << options.minari
            << "/data/main_data.hdf5 (Minari " << kMinariVersion << " layout, dataset id " << options.dataset_id << ")\n";
  return 0;
}

int RunDataImport(const DataOptions& options) {
  AtomicFile out(options.out);
  const MinariSummary summary = ImportMinari(options.file, &out);
  out.Commit();
  std::cout << "wrote " << summary.episodes << " episode records (" << summary.steps << " steps) to " << options.out << "\n";
  return 0;
}

void AddDataCommands(CLI::App* app, int* exit_code) {
  const auto tokenizer = std::make_shared<TokenizerOptions>();
  CLI::App* tokenizer_command = app->add_subcommand("tokenizer", "Train and inspect SentencePiece tokenizers");
  tokenizer_command->require_subcommand(1);
  CLI::App* train_tokenizer = tokenizer_command->add_subcommand("train", "Train a tokenizer model");
  auto* corpus = train_tokenizer->add_option("--corpus", tokenizer->corpus, "Text file, one sentence a line")
                     ->check(CLI::ExistingFile);
  auto* grammar = train_tokenizer->add_flag("--from-grammar", tokenizer->from_grammar,
                                            "Train on every training phrasing of every goal");
  corpus->excludes(grammar);
  train_tokenizer->add_option("--vocab", tokenizer->vocab_size, "Vocabulary size (an upper bound)")
      ->check(CLI::Range(8, 100000));
  train_tokenizer->add_option("--model-type", tokenizer->model_type, "SentencePiece model type")
      ->check(CLI::IsMember({"bpe", "unigram", "word", "char"}));
  train_tokenizer->add_option("--out", tokenizer->out, "Model file to write")->required();
  train_tokenizer->callback([=] {
    if (tokenizer->corpus.empty() && !tokenizer->from_grammar) {
      throw CLI::ValidationError("tokenizer train", "give --corpus FILE or --from-grammar");
    }
    *exit_code = RunTokenizerTrain(*tokenizer);
  });
  CLI::App* encode = tokenizer_command->add_subcommand("encode", "Print the pieces and ids of a text");
  encode->add_option("model", tokenizer->model, "Tokenizer model file")->required()->check(CLI::ExistingFile);
  encode->add_option("text", tokenizer->text, "Text to encode")->required();
  encode->add_option("--max-length", tokenizer->max_length, "Ids per instruction, BOS and EOS included")
      ->check(CLI::Range(3, 512));
  encode->callback([=] { *exit_code = RunTokenizerEncode(*tokenizer); });

  const auto data = std::make_shared<DataOptions>();
  CLI::App* data_command = app->add_subcommand("data", "Make and check instruction datasets (JSONL)");
  data_command->require_subcommand(1);
  CLI::App* generate = data_command->add_subcommand("generate", "Roll out a policy and write oracle-labelled records");
  AddConfig(generate, &data->config);
  AddBlocks(generate, &data->blocks, kBlocksHelp);
  generate->add_option("--episodes", data->episodes, "Episodes to roll out")->check(CLI::Range(1, 100000000));
  generate->add_option("--policy", data->policy, "random or expert")->check(CLI::IsMember({"random", "expert"}));
  AddSeed(generate, &data->seed, "Seed");
  generate->add_option("--split", data->split, "Goals: train or heldout")->check(CLI::IsMember({"train", "heldout"}));
  generate->add_option("--phrasing", data->phrasing, "Phrasings: train or heldout")
      ->check(CLI::IsMember({"train", "heldout"}));
  generate->add_option("--out", data->out, "JSONL file to write")->required();
  generate->add_flag("--pairs", data->pairs, "Write pair records (start, end, instruction) instead of episodes");
  generate->add_option("--prefer", data->prefer,
                       "With --pairs: goal kinds to describe first, in order (e.g. relation,near)")
      ->delimiter(',')
      ->check(CLI::IsMember({"relation", "region", "near"}));
  generate->add_flag("--spans", data->spans,
                     "With --pairs: each pair from a random span of its episode (a state and a later one), not start to end");
  generate->add_flag("--unlabelled", data->unlabelled,
                     "Write play episodes with no instruction, goal or achieved list (label them with data label)");
  generate->add_flag("--named-states", data->named_states, "Write states as named objects instead of vectors");
  generate->add_flag("--json", data->json, "Print the summary as JSON");
  generate->callback([=] { *exit_code = RunDataGenerate(*data); });
  CLI::App* check_data = data_command->add_subcommand("check", "Validate every line and print statistics");
  check_data->add_option("file", data->file, "JSONL dataset")->required()->check(CLI::ExistingFile);
  check_data->add_flag("--skip-bad", data->skip_bad, "Count and report bad lines instead of stopping at the first");
  check_data->add_flag("--json", data->json, "Print JSON");
  check_data->callback([=] { *exit_code = RunDataCheck(*data); });
  CLI::App* label = data_command->add_subcommand(
      "label", "Label episodes in hindsight with a generator: each gets its description of what the episode achieved");
  AddConfig(label, &data->config);
  label->add_option("file", data->file, "Episode JSONL (labelled or not)")->required()->check(CLI::ExistingFile);
  label->add_option("--generator", data->generator, "Generator directory (or a run directory holding generator/)")
      ->required()
      ->check(CLI::ExistingDirectory);
  label->add_option("--min-probability", data->min_probability, "Leave an episode unlabelled when no description is this likely")
      ->check(CLI::Range(0.0, 1.0));
  label->add_option("--out", data->out, "JSONL file to write")->required();
  label->add_flag("--json", data->json, "Print the summary as JSON");
  label->callback([=] { *exit_code = RunDataLabel(*data); });
  CLI::App* export_command = data_command->add_subcommand(
      "export", "Write episode records as a Minari dataset (HDF5), for offline-RL tools in Python");
  export_command->add_option("file", data->file, "Episode JSONL")->required()->check(CLI::ExistingFile);
  export_command->add_option("--minari", data->minari, "Dataset directory to write (DIR/data/main_data.hdf5)")->required();
  export_command->add_option("--dataset-id", data->dataset_id, "Minari's dataset id");
  export_command->callback([=] { *exit_code = RunDataExport(*data); });
  CLI::App* import_command = data_command->add_subcommand("import", "Read a Minari dataset of this world into episode records");
  import_command->add_option("dir", data->file, "Minari dataset directory (or its main_data.hdf5)")->required()->check(CLI::ExistingPath);
  import_command->add_option("--out", data->out, "JSONL file to write")->required();
  import_command->callback([=] { *exit_code = RunDataImport(*data); });
}

}  // namespace higher
