#include "instruction_gen/offline.h"

#include <algorithm>
#include <filesystem>
#include <numeric>
#include <random>

#include "data/records.h"
#include "envs/file_util.h"
#include "envs/json_fields.h"
#include "envs/language.h"
#include "envs/oracle.h"

namespace higher {
namespace {

constexpr const char* kGeneratorFormat = "higher.generator/1";
constexpr int kDecodeBatch = 256;  // rows decoded together in evaluation

}  // namespace

int KindOfText(const std::string& text) {
  const ParseResult parsed = Parse(text);
  return parsed.ok ? static_cast<int>(parsed.goal.kind) : -1;
}

PairSet ReadPairs(const std::vector<std::string>& paths, const Tokenizer& tokenizer, int num_blocks, int max_pairs) {
  const int obs_size = ObservationSize(num_blocks);
  PairSet pairs(obs_size, tokenizer.max_length());
  std::vector<int32_t> ids(tokenizer.max_length());
  for (const std::string& path : paths) {
    RecordReader reader(path, false);
    Record record;
    // One pair, its text tokenized; a text the tokenizer cannot hold names its line.
    auto add = [&](const float* start, const float* end, const std::string& text) {
      int count = 0;
      try {
        count = tokenizer.EncodePadded(text, ids.data());
      } catch (const TokenizerError& e) {
        throw DataError(path + ":" + std::to_string(reader.line()) + ": " + e.what());
      }
      pairs.Add(start, end, ids.data(), count, KindOfText(text));
    };
    while (reader.Next(&record) && (max_pairs == 0 || pairs.size() < max_pairs)) {
      const int blocks = record.kind == Record::Kind::kPair ? record.pair.num_blocks : record.episode.num_blocks;
      if (blocks != num_blocks) {
        throw DataError(path + ":" + std::to_string(reader.line()) + ": the record has " + std::to_string(blocks) +
                        " blocks, the config " + std::to_string(num_blocks));
      }
      if (record.kind == Record::Kind::kPair) {
        add(record.pair.start_state.data(), record.pair.end_state.data(), record.pair.instruction);
        continue;
      }
      const EpisodeRecord& e = record.episode;
      if (e.success) add(e.state(0), e.state(e.steps()), e.instruction);
      for (const std::string& text : e.achieved) {
        if (max_pairs == 0 || pairs.size() < max_pairs) add(e.state(0), e.state(e.steps()), text);
      }
    }
  }
  return pairs;
}

void TrainGeneratorOffline(InstructionGenerator* generator, const PairSet& pairs, int epochs, int batch_size,
                           uint64_t seed, const std::function<void(int, double)>& on_epoch) {
  if (pairs.size() == 0) throw std::runtime_error("no training pairs");
  std::mt19937_64 rng(seed);
  std::vector<int> order(pairs.size());
  std::iota(order.begin(), order.end(), 0);
  for (int epoch = 0; epoch < epochs; ++epoch) {
    std::shuffle(order.begin(), order.end(), rng);
    double loss = 0;
    int batches = 0;
    for (size_t begin = 0; begin < order.size(); begin += batch_size) {
      const std::vector<int> rows(order.begin() + begin, order.begin() + std::min(order.size(), begin + batch_size));
      loss += generator->TrainStep(pairs, rows);
      ++batches;
    }
    if (on_epoch) on_epoch(epoch + 1, loss / batches);
  }
}

GeneratorReport EvaluateGenerator(const InstructionGenerator& generator, const PairSet& pairs,
                                  const Tokenizer& tokenizer, const EnvConfig& env, int beam_width) {
  GeneratorReport report;
  report.beam_width = beam_width;
  report.pairs = pairs.size();
  if (pairs.size() == 0) return report;
  std::vector<int> all(pairs.size());
  std::iota(all.begin(), all.end(), 0);
  report.token_accuracy = generator.TokenAccuracy(pairs, all);

  // The best description of each pair, in batches; the oracle judges it against the two states.
  const Oracle oracle(env);
  std::vector<int> count_by_kind(kNumGoalKinds + 1, 0), correct_by_kind(kNumGoalKinds + 1, 0);
  int exact = 0, correct = 0;
  for (int begin = 0; begin < pairs.size(); begin += kDecodeBatch) {
    const int n = std::min(kDecodeBatch, pairs.size() - begin);
    const Descriptions d = beam_width > 1 ? generator.Beam(pairs.start(begin), pairs.end(begin), n, beam_width, 1)
                                          : generator.Greedy(pairs.start(begin), pairs.end(begin), n);
    for (int i = 0; i < n; ++i) {
      const int row = begin + i;
      const std::string text = tokenizer.Decode(d.ids(i, 0), d.count(i, 0));
      exact += text == tokenizer.Decode(pairs.ids(row), pairs.counts[row]);
      const DescriptionVerdict verdict = JudgeDescription(oracle, text, pairs.start(row), pairs.end(row), env.num_blocks);
      count_by_kind[verdict.kind] += 1;
      correct += verdict.achieved;
      correct_by_kind[verdict.kind] += verdict.achieved;
    }
  }
  report.exact_match = static_cast<double>(exact) / pairs.size();
  report.oracle_precision = static_cast<double>(correct) / pairs.size();
  for (int k = 0; k <= kNumGoalKinds; ++k) {
    if (count_by_kind[k] == 0) continue;
    report.by_kind.push_back(
        {VerdictKindName(k), {count_by_kind[k], static_cast<double>(correct_by_kind[k]) / count_by_kind[k]}});
  }
  return report;
}

nlohmann::json GeneratorReport::ToJson() const {
  nlohmann::json kinds = nlohmann::json::object();
  for (const auto& [name, figures] : by_kind) kinds[name] = {{"count", figures.first}, {"oracle_precision", figures.second}};
  return {{"pairs", pairs},
          {"token_accuracy", token_accuracy},
          {"exact_match", exact_match},
          {"oracle_precision", oracle_precision},
          {"beam_width", beam_width},
          {"by_kind", kinds}};
}

void SaveGeneratorDir(const std::string& dir, const GeneratorConfig& config, const EnvConfig& env,
                      const Tokenizer& tokenizer, const InstructionGenerator& generator, const nlohmann::json& report) {
  std::filesystem::create_directories(dir);
  WriteFileAtomically(dir + "/generator.bin", generator.Serialize());
  tokenizer.Save(dir + "/tokenizer.model");
  const nlohmann::json meta = {{"format", kGeneratorFormat},
                               {"generator", GeneratorConfigToJson(config)},
                               {"num_blocks", env.num_blocks},
                               {"token_length", tokenizer.max_length()},
                               {"report", report}};
  WriteFileAtomically(dir + "/generator.json", meta.dump(2) + "\n");
}

GeneratorDir LoadGeneratorDir(const std::string& dir) {
  const std::string meta_path = dir + "/generator.json";
  if (!std::filesystem::exists(meta_path)) {
    throw std::runtime_error(dir + ": not a generator directory (no generator.json)");
  }
  const nlohmann::json meta = ReadJsonFile(meta_path);
  if (!meta.is_object() || meta.value("format", "") != kGeneratorFormat) {
    throw std::runtime_error(meta_path + ": expected \"format\": \"" + kGeneratorFormat + "\"");
  }
  GeneratorDir out;
  if (!meta.contains("generator") || !meta.contains("num_blocks") || !meta["num_blocks"].is_number_integer()) {
    throw std::runtime_error(meta_path + ": expected \"generator\" and an integer \"num_blocks\"");
  }
  out.config = GeneratorConfigFromJson(meta["generator"], meta_path + ": generator");
  out.num_blocks = meta["num_blocks"];
  out.report = meta.value("report", nlohmann::json::object());
  if (!ReadFile(dir + "/tokenizer.model", &out.tokenizer_bytes)) throw std::runtime_error(dir + "/tokenizer.model: cannot open");
  if (!ReadFile(dir + "/generator.bin", &out.network_bytes)) throw std::runtime_error(dir + "/generator.bin: cannot open");
  return out;
}

OpenedGenerator OpenGenerator(const std::string& path, int num_blocks, int max_length) {
  OpenedGenerator out;
  out.dir = std::filesystem::exists(path + "/generator/generator.json") ? path + "/generator" : path;
  const GeneratorDir dir = LoadGeneratorDir(out.dir);
  if (dir.num_blocks != num_blocks) {
    throw std::runtime_error(out.dir + ": the generator is for " + std::to_string(dir.num_blocks) + " blocks, not " +
                             std::to_string(num_blocks));
  }
  out.tokenizer = std::make_unique<Tokenizer>(Tokenizer::FromBytes(dir.tokenizer_bytes, max_length));
  out.network = std::make_unique<InstructionGenerator>(dir.config, ObservationSize(num_blocks),
                                                       out.tokenizer->vocab_size(), max_length, 0);
  out.network->Deserialize(dir.network_bytes);
  return out;
}

}  // namespace higher
