#include "instruction_gen/offline.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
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
constexpr size_t kErrorExamples = 12;  // wrong relation descriptions quoted in the report

}  // namespace

PairSet PairsFromBytes(const std::string& bytes, int observation_size, int token_length, const std::string& what) {
  PairSet pairs(observation_size, token_length);
  ByteReader in(bytes, 0, what);
  try {
    GetPairs(&in, &pairs);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
  return pairs;
}

PairSet ReadPairs(const std::vector<std::string>& paths, const Tokenizer& tokenizer, int num_blocks, int max_pairs,
                  int* heldout_dropped) {
  const int obs_size = ObservationSize(num_blocks);
  PairSet pairs(obs_size, tokenizer.max_length());
  std::vector<int32_t> ids(tokenizer.max_length());
  for (const std::string& path : paths) {
    RecordReader reader(path, false);
    Record record;
    // One pair, its text tokenized; a text the tokenizer cannot hold names its line.
    auto add = [&](const float* start, const float* end, const std::string& text) {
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
      pairs.Add(start, end, ids.data(), count, parsed.ok ? static_cast<int>(parsed.goal.kind) : -1);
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

  // The best description of each pair, in batches; the oracle judges it against the two states.
  const Oracle oracle(env);
  std::vector<int> count_by_kind(kNumVerdictKinds, 0), correct_by_kind(kNumVerdictKinds, 0);
  int exact = 0, correct = 0;
  report.relation_errors.assign(kNumRelationErrors, 0);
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
      report.relation_records += pairs.kinds[row] == static_cast<int>(GoalKind::kRelation);
      if (verdict.kind == static_cast<int>(GoalKind::kRelation) && !verdict.achieved) {
        WorldState from, to;
        DecodeObservation(pairs.start(row), env.num_blocks, &from);
        DecodeObservation(pairs.end(row), env.num_blocks, &to);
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
      }
    }
  }
  report.exact_match = static_cast<double>(exact) / pairs.size();
  report.oracle_precision = static_cast<double>(correct) / pairs.size();
  for (int k = 0; k < kNumVerdictKinds; ++k) {
    if (count_by_kind[k] == 0) continue;
    report.by_kind.push_back(
        {VerdictKindName(k), {count_by_kind[k], static_cast<double>(correct_by_kind[k]) / count_by_kind[k]}});
  }
  return report;
}

nlohmann::json GeneratorReport::ToJson() const {
  nlohmann::json kinds = nlohmann::json::object();
  for (const auto& [name, figures] : by_kind) kinds[name] = {{"count", figures.first}, {"oracle_precision", figures.second}};
  nlohmann::json errors = nlohmann::json::object();
  for (size_t e = 0; e < relation_errors.size(); ++e) errors[RelationErrorName(static_cast<RelationError>(e))] = relation_errors[e];
  errors["near_threshold"] = relation_errors_near_threshold;
  return {{"pairs", pairs},
          {"token_accuracy", token_accuracy},
          {"exact_match", exact_match},
          {"oracle_precision", oracle_precision},
          {"beam_width", beam_width},
          {"by_kind", kinds},
          {"relation_records", relation_records},
          {"relation_errors", errors},
          {"relation_error_examples", relation_error_examples}};
}

void PutPairs(std::string* out, const PairSet& pairs) {
  PutVector(out, pairs.starts);
  PutVector(out, pairs.ends);
  PutVector(out, pairs.tokens);
  PutVector(out, pairs.counts);
  PutVector(out, pairs.kinds);
}

void GetPairs(ByteReader* in, PairSet* pairs) {
  in->GetVector(&pairs->starts);
  in->GetVector(&pairs->ends);
  in->GetVector(&pairs->tokens);
  in->GetVector(&pairs->counts);
  in->GetVector(&pairs->kinds);
  const size_t n = pairs->counts.size();
  if (pairs->kinds.size() != n || pairs->starts.size() != n * pairs->observation_size ||
      pairs->ends.size() != n * pairs->observation_size || pairs->tokens.size() != n * pairs->token_length) {
    throw std::runtime_error("pairs of another shape than this config makes");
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
    std::string bytes(kPairsMagic);
    PutPairs(&bytes, *training_pairs);
    write("pairs.bin", bytes);
  }
  write("tokenizer.model", tokenizer.bytes());
  const nlohmann::json meta = {{"format", kGeneratorFormat},
                               {"generator", GeneratorConfigToJson(config)},
                               {"num_blocks", env.num_blocks},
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
  if (!meta.contains("generator") || !meta.contains("num_blocks") || !meta["num_blocks"].is_number_integer()) {
    throw std::runtime_error(meta_path + ": expected \"generator\" and an integer \"num_blocks\"");
  }
  out.config = GeneratorConfigFromJson(meta["generator"], meta_path + ": generator");
  // Generators written before pair_geometry existed read offsets alone.
  if (!meta["generator"].contains("pair_geometry")) out.config.pair_geometry = false;
  if (!meta["generator"].contains("input_feeding")) out.config.input_feeding = false;
  if (!meta["generator"].contains("colour_keys")) out.config.colour_keys = false;
  if (!meta["generator"].contains("decoder")) out.config.decoder = "text";
  if (!meta["generator"].contains("describe_nothing")) out.config.describe_nothing = false;
  out.num_blocks = meta["num_blocks"];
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
    if (bytes.compare(0, std::strlen(kPairsMagic), kPairsMagic) != 0) {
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
  if (dir.num_blocks != num_blocks) {
    throw std::runtime_error(out.dir + ": the generator is for " + std::to_string(dir.num_blocks) + " blocks, not " +
                             std::to_string(num_blocks));
  }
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
