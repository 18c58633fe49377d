// higher tokenizer train | encode, higher data generate | check
#include <fstream>
#include <iostream>

#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/progress.h"
#include "data/dataset_tools.h"
#include "tokenizer/tokenizer.h"

namespace higher {

int RunTokenizerTrain(const TokenizerOptions& options) {
  std::vector<std::string> sentences;
  if (options.from_grammar) {
    sentences = GrammarCorpus();
  } else {
    std::ifstream in(options.corpus);
    if (!in) throw std::runtime_error(options.corpus + ": cannot open corpus");
    for (std::string line; std::getline(in, line);) {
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
  const EnvConfig config = LoadProjectConfig(options.config).env;
  GenerateOptions generate;
  generate.episodes = options.episodes;
  generate.policy = options.policy == "expert" ? DataPolicy::kExpert : DataPolicy::kRandom;
  generate.seed = options.seed;
  generate.split = options.split == "heldout" ? GoalSplit::kHeldout : GoalSplit::kTrain;
  generate.phrasing = options.phrasing == "heldout" ? PhrasingSplit::kHeldout : PhrasingSplit::kTrain;
  generate.pairs = options.pairs;
  generate.form = options.named_states ? StateForm::kNamed : StateForm::kVector;
  generate.spans = options.spans;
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

}  // namespace higher
