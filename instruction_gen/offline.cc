#include "instruction_gen/offline.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <numeric>
#include <random>

#include "base/bytes.h"
#include "data/records.h"
#include "base/file_util.h"
#include "base/json_fields.h"
#include "envs/language.h"
#include "envs/oracle.h"

namespace higher {
namespace {

constexpr const char* kGeneratorFormat = "higher.generator/1";
constexpr int kDecodeBatch = 256;  // rows decoded together in evaluation
constexpr char kPairsMagic[] = "HIGHER-PAIRS/1";
constexpr char kPairsWithSizesMagic[] = "HIGHER-PAIRS/2";  // pairs of several block counts
constexpr size_t kErrorExamples = 12;  // wrong relation descriptions quoted in the report

// generator.json's "num_blocks": the count, or the counts as text ("2-5") for several.
nlohmann::json BlockCountsJson(const EnvConfig& env) {
  return MixedBlocks(env) ? nlohmann::json(BlockCountsText(env.block_counts)) : nlohmann::json(env.num_blocks);
}
std::vector<int> BlockCountsFromJson(const nlohmann::json& value) {
  if (value.is_number_integer()) return ParseBlockCounts(std::to_string(value.get<int>()), "num_blocks");
  if (value.is_string()) return ParseBlockCounts(value.get<std::string>(), "num_blocks");
  throw std::runtime_error("expected a block count or counts as text (\"2-5\")");
}

}  // namespace

PairSet PairsOfDir(const GeneratorDir& dir, int token_length, const std::string& what) {
  PairSet pairs(ObservationSize(dir.num_blocks), token_length);
  ByteReader in(dir.pairs_bytes, 0, what);
  try {
    GetPairs(&in, &pairs, dir.pairs_with_sizes);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
  return pairs;
}

PairSet ReadPairs(const std::vector<std::string>& paths, const Tokenizer& tokenizer, const std::vector<int>& block_counts,
                  int max_pairs, int* heldout_dropped) {
  PairSet pairs(ObservationSize(block_counts.back()), tokenizer.max_length());
  std::vector<int32_t> ids(tokenizer.max_length());
  for (const std::string& path : paths) {
    RecordReader reader(path, false);
    Record record;
    // One pair, its text tokenized; a text the tokenizer cannot hold names its line.
    auto add = [&](const float* start, const float* end, const std::string& text, int num_blocks) {
      const ParseResult parsed = Parse(text);
      if (parsed.ok && SplitOf(parsed.goal) == GoalSplit::kHeldout) {
        if (heldout_dropped != nullptr) ++*heldout_dropped;
        return;
      }
      int count = 0;
      try {
        count = tokenizer.EncodePadded(text, ids.data());
      } catch (const TokenizerError& e) {
        throw DataError(path + ":" + std::to_string(reader.line()) + ": " + e.what());
      }
      pairs.Add(start, end, ids.data(), count, parsed.ok ? static_cast<int>(parsed.goal.kind) : -1,
                ObservationSize(num_blocks));
    };
    while (reader.Next(&record) && (max_pairs == 0 || pairs.size() < max_pairs)) {
      const int blocks = record.kind == Record::Kind::kPair ? record.pair.num_blocks : record.episode.num_blocks;
      if (std::find(block_counts.begin(), block_counts.end(), blocks) == block_counts.end()) {
        throw DataError(path + ":" + std::to_string(reader.line()) + ": the record has " + std::to_string(blocks) +
                        " blocks, the config " + BlockCountsText(block_counts));
      }
      if (record.kind == Record::Kind::kPair) {
        add(record.pair.start_state.data(), record.pair.end_state.data(), record.pair.instruction, blocks);
        continue;
      }
      const EpisodeRecord& e = record.episode;
      if (e.success) add(e.state(0), e.state(e.steps()), e.instruction, blocks);
      for (const std::string& text : e.achieved) {
        if (max_pairs == 0 || pairs.size() < max_pairs) add(e.state(0), e.state(e.steps()), text, blocks);
      }
    }
  }
  return pairs;
}

const char* RelationErrorName(RelationError error) {
  static constexpr const char* kNames[kNumRelationErrors] = {
      "held_at_start", "wrong_subject", "wrong_reference", "opposite_direction", "perpendicular_direction",
      "none_achieved", "other"};
  return kNames[static_cast<int>(error)];
}

RelationErrorVerdict ClassifyRelationError(const EnvConfig& env, const Goal& described, const WorldState& start,
                                           const WorldState& end) {
  const Oracle oracle(env);
  RelationErrorVerdict verdict;
  const bool held_at_start = oracle.Satisfied(described, start);
  // Near a limit: the offset's cosine to the direction, or its length, at the deciding state.
  const WorldState& deciding = held_at_start ? start : end;
  const int s = deciding.SlotOf(described.subject), r = deciding.SlotOf(described.reference);
  if (s >= 0 && r >= 0 && s != r) {
    const Eigen::Vector2d offset = deciding.positions[s] - deciding.positions[r];
    const double distance = offset.norm();
    const double cosine = distance > 0 ? offset.dot(RelationDirection(described.relation)) / distance : 0.0;
    verdict.near_threshold = std::abs(cosine - env.relation_cos) < kThresholdMargin ||
                             std::abs(distance - env.relation_distance) < kThresholdDistance;
  }
  if (held_at_start) {
    verdict.error = RelationError::kHeldAtStart;
    return verdict;
  }
  // Against the achieved relations, the first explanation that fits, in the enum's order.
  std::vector<Goal> achieved;
  for (const Goal& goal : oracle.Achieved(start, end)) {
    if (goal.kind == GoalKind::kRelation) achieved.push_back(goal);
  }
  if (achieved.empty()) {
    verdict.error = RelationError::kNoneAchieved;
    return verdict;
  }
  auto any = [&](const std::function<bool(const Goal&)>& fits) {
    return std::any_of(achieved.begin(), achieved.end(), fits);
  };
  const Goal& d = described;
  if (any([&](const Goal& a) { return a.subject != d.subject && a.relation == d.relation && a.reference == d.reference; })) {
    verdict.error = RelationError::kWrongSubject;
  } else if (any([&](const Goal& a) { return a.subject == d.subject && a.relation == d.relation && a.reference != d.reference; })) {
    verdict.error = RelationError::kWrongReference;
  } else if (any([&](const Goal& a) { return a.subject == d.subject && a.relation != d.relation && a.reference == d.reference; })) {
    const bool opposite = any([&](const Goal& a) {
      return a.subject == d.subject && a.reference == d.reference &&
             RelationDirection(a.relation).dot(RelationDirection(d.relation)) < 0;
    });
    verdict.error = opposite ? RelationError::kOppositeDirection : RelationError::kPerpendicularDirection;
  }
  return verdict;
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

  // The best description of each pair, in batches of one block count; the oracle judges it
  // against the two states.
  const Oracle oracle(env);
  std::vector<int> count_by_kind(kNumVerdictKinds, 0), correct_by_kind(kNumVerdictKinds, 0);
  std::map<int, std::pair<std::vector<int>, std::vector<int>>> by_blocks;  // count -> (per kind: count, correct)
  int exact = 0, correct = 0;
  report.relation_errors.assign(kNumRelationErrors, 0);
  auto judge = [&](int row, int num_blocks, const std::string& text) {
    exact += text == tokenizer.Decode(pairs.ids(row), pairs.counts[row]);
    const DescriptionVerdict verdict = JudgeDescription(oracle, text, pairs.start(row), pairs.end(row), num_blocks);
    count_by_kind[verdict.kind] += 1;
    correct += verdict.achieved;
    correct_by_kind[verdict.kind] += verdict.achieved;
    auto& [blocks_count, blocks_correct] = by_blocks[num_blocks];
    blocks_count.resize(kNumVerdictKinds), blocks_correct.resize(kNumVerdictKinds);
    blocks_count[verdict.kind] += 1;
    blocks_correct[verdict.kind] += verdict.achieved;
    report.relation_records += pairs.kinds[row] == static_cast<int>(GoalKind::kRelation);
    if (verdict.kind != static_cast<int>(GoalKind::kRelation) || verdict.achieved) return;
    WorldState from, to;
    DecodeObservation(pairs.start(row), num_blocks, &from);
    DecodeObservation(pairs.end(row), num_blocks, &to);
    const RelationErrorVerdict error = ClassifyRelationError(env, Parse(text).goal, from, to);
    report.relation_errors[static_cast<int>(error.error)] += 1;
    report.relation_errors_near_threshold += error.near_threshold;
    if (report.relation_error_examples.size() < kErrorExamples) {
      nlohmann::json achieved = nlohmann::json::array();
      for (const Goal& goal : oracle.Achieved(from, to)) achieved.push_back(GoalKey(goal));
      report.relation_error_examples.push_back({{"described", text},
                                                {"record", tokenizer.Decode(pairs.ids(row), pairs.counts[row])},
                                                {"error", RelationErrorName(error.error)},
                                                {"near_threshold", error.near_threshold},
                                                {"achieved", achieved}});
    }
  };
  for (const std::vector<int>& rows : RowsBySize(pairs, all)) {
    const int size = pairs.row_size(rows.front());
    for (size_t begin = 0; begin < rows.size(); begin += kDecodeBatch) {
      const int n = static_cast<int>(std::min<size_t>(kDecodeBatch, rows.size() - begin));
      std::vector<float> starts(static_cast<size_t>(n) * size), ends(starts.size());
      for (int i = 0; i < n; ++i) {
        std::copy_n(pairs.start(rows[begin + i]), size, starts.data() + static_cast<size_t>(i) * size);
        std::copy_n(pairs.end(rows[begin + i]), size, ends.data() + static_cast<size_t>(i) * size);
      }
      const Descriptions d = beam_width > 1 ? generator.Beam(starts.data(), ends.data(), n, beam_width, 1, size)
                                            : generator.Greedy(starts.data(), ends.data(), n, size);
      for (int i = 0; i < n; ++i) judge(rows[begin + i], BlockCountOf(size), tokenizer.Decode(d.ids(i, 0), d.count(i, 0)));
    }
  }
  report.exact_match = static_cast<double>(exact) / pairs.size();
  report.oracle_precision = static_cast<double>(correct) / pairs.size();
  auto kinds = [](const std::vector<int>& counts, const std::vector<int>& right) {
    std::vector<std::pair<std::string, std::pair<int, double>>> out;
    for (int k = 0; k < kNumVerdictKinds; ++k) {
      if (counts[k] > 0) out.push_back({VerdictKindName(k), {counts[k], static_cast<double>(right[k]) / counts[k]}});
    }
    return out;
  };
  report.by_kind = kinds(count_by_kind, correct_by_kind);
  if (by_blocks.size() > 1) {
    for (const auto& [blocks, figures] : by_blocks) report.by_blocks.push_back({blocks, kinds(figures.first, figures.second)});
  }
  return report;
}

nlohmann::json GeneratorReport::ToJson() const {
  auto kinds_json = [](const std::vector<std::pair<std::string, std::pair<int, double>>>& by) {
    nlohmann::json kinds = nlohmann::json::object();
    for (const auto& [name, figures] : by) kinds[name] = {{"count", figures.first}, {"oracle_precision", figures.second}};
    return kinds;
  };
  const nlohmann::json kinds = kinds_json(by_kind);
  nlohmann::json errors = nlohmann::json::object();
  for (size_t e = 0; e < relation_errors.size(); ++e) errors[RelationErrorName(static_cast<RelationError>(e))] = relation_errors[e];
  errors["near_threshold"] = relation_errors_near_threshold;
  nlohmann::json out = {{"pairs", pairs},
          {"token_accuracy", token_accuracy},
          {"exact_match", exact_match},
          {"oracle_precision", oracle_precision},
          {"beam_width", beam_width},
          {"by_kind", kinds},
          {"relation_records", relation_records},
          {"relation_errors", errors},
          {"relation_error_examples", relation_error_examples}};
  if (by_blocks.empty()) return out;
  // Pairs of several block counts: each count's precision, overall and by kind.
  nlohmann::json blocks_json = nlohmann::json::object();
  for (const auto& [blocks, by] : by_blocks) {
    int count = 0;
    double right = 0;
    for (const auto& [name, figures] : by) count += figures.first, right += figures.first * figures.second;
    blocks_json[std::to_string(blocks)] = {{"pairs", count}, {"oracle_precision", count > 0 ? right / count : 0.0},
                                           {"by_kind", kinds_json(by)}};
  }
  out["by_blocks"] = blocks_json;
  return out;
}

void PutPairs(std::string* out, const PairSet& pairs, bool with_sizes) {
  PutVector(out, pairs.starts);
  PutVector(out, pairs.ends);
  PutVector(out, pairs.tokens);
  PutVector(out, pairs.counts);
  PutVector(out, pairs.kinds);
  if (with_sizes) PutVector(out, pairs.sizes);
}

void GetPairs(ByteReader* in, PairSet* pairs, bool with_sizes) {
  in->GetVector(&pairs->starts);
  in->GetVector(&pairs->ends);
  in->GetVector(&pairs->tokens);
  in->GetVector(&pairs->counts);
  in->GetVector(&pairs->kinds);
  pairs->sizes.clear();
  if (with_sizes) in->GetVector(&pairs->sizes);
  const size_t n = pairs->counts.size();
  if (pairs->kinds.size() != n || pairs->starts.size() != n * pairs->observation_size ||
      pairs->ends.size() != n * pairs->observation_size || pairs->tokens.size() != n * pairs->token_length ||
      (!pairs->sizes.empty() && pairs->sizes.size() != n)) {
    throw std::runtime_error("pairs of another shape than this config makes");
  }
  for (int16_t size : pairs->sizes) {
    if (size > pairs->observation_size || size < ObservationSize(2) || ObservationSize(BlockCountOf(size)) != size) {
      throw std::runtime_error("a pair of " + std::to_string(size) + " floats, not a block count's observation");
    }
  }
}

namespace {

// A file's FNV-1a checksum as generator.json records it: 16 hex digits.
std::string ChecksumText(const std::string& bytes) {
  char text[17];
  std::snprintf(text, sizeof(text), "%016llx", static_cast<unsigned long long>(Checksum(bytes.data(), bytes.size())));
  return text;
}

}  // namespace

void SaveGeneratorDir(const std::string& dir, const GeneratorConfig& config, const EnvConfig& env,
                      const Tokenizer& tokenizer, const InstructionGenerator& generator, const nlohmann::json& report,
                      const PairSet* training_pairs) {
  std::filesystem::create_directories(dir);
  // Each file's checksum goes into generator.json, which LoadGeneratorDir checks.
  nlohmann::json checksums = nlohmann::json::object();
  auto write = [&](const std::string& name, const std::string& bytes) {
    WriteFileAtomically(dir + "/" + name, bytes);
    checksums[name] = ChecksumText(bytes);
  };
  write("generator.bin", generator.Serialize());
  if (training_pairs != nullptr) {
    const bool with_sizes = !training_pairs->sizes.empty();
    std::string bytes(with_sizes ? kPairsWithSizesMagic : kPairsMagic);
    PutPairs(&bytes, *training_pairs, with_sizes);
    write("pairs.bin", bytes);
  }
  write("tokenizer.model", tokenizer.bytes());
  const nlohmann::json meta = {{"format", kGeneratorFormat},
                               {"generator", GeneratorConfigToJson(config)},
                               {"num_blocks", BlockCountsJson(env)},
                               {"token_length", tokenizer.max_length()},
                               {"checksums", checksums},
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
  if (!meta.contains("generator") || !meta.contains("num_blocks")) {
    throw std::runtime_error(meta_path + ": expected \"generator\" and \"num_blocks\"");
  }
  try {
    out.block_counts = BlockCountsFromJson(meta["num_blocks"]);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(meta_path + ": " + e.what());
  }
  out.config = GeneratorConfigFromJson(meta["generator"], meta_path + ": generator");
  // Generators written before pair_geometry existed read offsets alone.
  if (!meta["generator"].contains("pair_geometry")) out.config.pair_geometry = false;
  if (!meta["generator"].contains("input_feeding")) out.config.input_feeding = false;
  if (!meta["generator"].contains("colour_keys")) out.config.colour_keys = false;
  if (!meta["generator"].contains("decoder")) out.config.decoder = "text";
  if (!meta["generator"].contains("describe_nothing")) out.config.describe_nothing = false;
  out.num_blocks = out.block_counts.back();
  out.report = meta.value("report", nlohmann::json::object());
  // A file whose bytes are not those generator.json recorded is named (#37: a generator.bin with
  // a bad CRC loaded and described with changed probabilities). Directories written before the
  // checksums were recorded are read as they are.
  const nlohmann::json checksums = meta.value("checksums", nlohmann::json::object());
  auto check = [&](const std::string& name, const std::string& bytes) {
    if (checksums.contains(name) && checksums[name] != ChecksumText(bytes)) {
      throw std::runtime_error(dir + "/" + name + ": its bytes differ from those generator.json records (corrupted, "
                               "or replaced after it was written?)");
    }
  };
  if (!ReadFile(dir + "/tokenizer.model", &out.tokenizer_bytes)) throw std::runtime_error(dir + "/tokenizer.model: cannot open");
  if (!ReadFile(dir + "/generator.bin", &out.network_bytes)) throw std::runtime_error(dir + "/generator.bin: cannot open");
  check("tokenizer.model", out.tokenizer_bytes);
  check("generator.bin", out.network_bytes);
  const std::string pairs_path = dir + "/pairs.bin";
  if (std::filesystem::exists(pairs_path)) {
    std::string bytes;
    if (!ReadFile(pairs_path, &bytes)) throw std::runtime_error(pairs_path + ": cannot open");
    check("pairs.bin", bytes);
    out.pairs_with_sizes = bytes.compare(0, std::strlen(kPairsWithSizesMagic), kPairsWithSizesMagic) == 0;
    if (!out.pairs_with_sizes && bytes.compare(0, std::strlen(kPairsMagic), kPairsMagic) != 0) {
      throw std::runtime_error(pairs_path + ": expected a file that starts \"" + kPairsMagic + "\"");
    }
    out.pairs_bytes = bytes.substr(std::strlen(kPairsMagic));
  }
  return out;
}

void RecordGeneratorChecksums(const std::string& dir) {
  nlohmann::json meta = ReadJsonFile(dir + "/generator.json");
  nlohmann::json checksums = nlohmann::json::object();
  for (const char* name : {"generator.bin", "pairs.bin", "tokenizer.model"}) {
    std::string bytes;
    if (ReadFile(dir + "/" + name, &bytes)) checksums[name] = ChecksumText(bytes);
  }
  meta["checksums"] = checksums;
  WriteFileAtomically(dir + "/generator.json", meta.dump(2) + "\n");
}

OpenedGenerator OpenGenerator(const std::string& path, int num_blocks, int max_length) {
  OpenedGenerator out;
  out.dir = std::filesystem::exists(path + "/generator/generator.json") ? path + "/generator" : path;
  const GeneratorDir dir = LoadGeneratorDir(out.dir);
  // A truncated or foreign file is named, not blamed on the network's shapes.
  try {
    out.tokenizer = std::make_unique<Tokenizer>(Tokenizer::FromBytes(dir.tokenizer_bytes, max_length));
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(out.dir + "/tokenizer.model: " + e.what() + " (truncated or not this generator's?)");
  }
  out.network = std::make_unique<InstructionGenerator>(dir.config, ObservationSize(num_blocks),
                                                       out.tokenizer->vocab_size(), max_length, 0);
  out.network->SetTokenizer(*out.tokenizer);
  try {
    out.network->Deserialize(dir.network_bytes);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(out.dir + "/generator.bin: " + e.what() + " (truncated, or written for another config?)");
  }
  return out;
}

}  // namespace higher
