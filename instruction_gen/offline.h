// The generator outside a run: pairs from dataset files, training, a validation report that
// the oracle scores, and the generator directory (network, tokenizer, config, report).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "envs/config.h"
#include "base/bytes.h"
#include "envs/goal.h"
#include "instruction_gen/config.h"
#include "instruction_gen/models.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// Pairs from pair records and from successful episode records (start, end, instruction), and
// from episode records' "achieved" lists, in rows of the largest of block_counts. Throws
// DataError (FILE:LINE) on a bad line or one of a count not in block_counts; stops after
// max_pairs (0: no limit). A text that names a held-out goal is dropped (the protocol: held-out
// goals never reach training, not even through a generator's dataset) and counted in
// *heldout_dropped when given.
PairSet ReadPairs(const std::vector<std::string>& paths, const Tokenizer& tokenizer, const std::vector<int>& block_counts,
                  int max_pairs = 0, int* heldout_dropped = nullptr);

// The pairs of a GeneratorDir's pairs.bin; throws std::runtime_error naming `what`.
struct GeneratorDir;
PairSet PairsOfDir(const GeneratorDir& dir, int token_length, const std::string& what);

struct GeneratorReport {
  int pairs = 0;                   // validation pairs
  double token_accuracy = 0;       // teacher-forced next-token accuracy
  double exact_match = 0;          // decoded text equal to the record's text
  double oracle_precision = 0;     // decoded text parses, holds at the end and not at the start
  int beam_width = 1;
  // By the goal kind the generated text names ("unparsed" when it does not parse).
  std::vector<std::pair<std::string, std::pair<int, double>>> by_kind;  // kind -> (count, precision)
  // With pairs of several block counts, by_kind for each count (ascending).
  std::vector<std::pair<int, std::vector<std::pair<std::string, std::pair<int, double>>>>> by_blocks;
  int relation_records = 0;        // validation records whose own text names a relation
  // The wrong relation descriptions by what is wrong with them (RelationErrorName's names).
  std::vector<int> relation_errors;
  int relation_errors_near_threshold = 0;  // of those, how many lie near the cone or distance limit
  nlohmann::json relation_error_examples = nlohmann::json::array();  // the first few, to read
  nlohmann::json ToJson() const;
};

// What is wrong with a relation description that does not hold as achieved, measured against
// the relations that were achieved (both ways of saying each): it held already at the start; an
// achieved relation differs from it only in its subject, only in its reference, or only in its
// direction, the opposite one (left for right: the two blocks' roles mixed up) or a
// perpendicular one; no relation was achieved at all; or none of these.
enum class RelationError {
  kHeldAtStart, kWrongSubject, kWrongReference, kOppositeDirection, kPerpendicularDirection, kNoneAchieved, kOther
};
constexpr int kNumRelationErrors = 7;
const char* RelationErrorName(RelationError error);  // "held_at_start", "wrong_subject", ...
struct RelationErrorVerdict {
  RelationError error = RelationError::kOther;
  // The deciding state (the start when it held there, else the end) lies within
  // kThresholdMargin of the cone's cosine or kThresholdDistance of the distance limit.
  bool near_threshold = false;
};
constexpr double kThresholdMargin = 0.05;    // in cosine
constexpr double kThresholdDistance = 0.02;  // in metres
RelationErrorVerdict ClassifyRelationError(const EnvConfig& env, const Goal& described, const WorldState& start,
                                           const WorldState& end);

// Epochs over the pairs in shuffled batches; on_epoch(epoch, loss) after each, may be empty.
void TrainGeneratorOffline(InstructionGenerator* generator, const PairSet& pairs, int epochs, int batch_size,
                           uint64_t seed, const std::function<void(int, double)>& on_epoch);

// Decodes greedily (beam_width 1) or takes the best of beam_width beams.
GeneratorReport EvaluateGenerator(const InstructionGenerator& generator, const PairSet& pairs,
                                  const Tokenizer& tokenizer, const EnvConfig& env, int beam_width = 1);

// Pairs as bytes (the relabel checkpoint's and pairs.bin's layout), and back; with_sizes also
// the rows' own sizes (a set of several block counts; without, the layout of one count's set is
// what it always was). Get throws std::runtime_error when the bytes do not hold pairs of the
// set's shape.
void PutPairs(std::string* out, const PairSet& pairs, bool with_sizes);
void GetPairs(ByteReader* in, PairSet* pairs, bool with_sizes);

// A generator directory: generator.bin, tokenizer.model, generator.json and, when given, the
// pairs it was trained on as pairs.bin (for rehearsal in online retraining); written atomically.
void SaveGeneratorDir(const std::string& dir, const GeneratorConfig& config, const EnvConfig& env,
                      const Tokenizer& tokenizer, const InstructionGenerator& generator, const nlohmann::json& report,
                      const PairSet* training_pairs = nullptr);

struct GeneratorDir {
  GeneratorConfig config;
  // The block counts it was trained on (generator.json's "num_blocks": 3, or "2-5"), ascending;
  // num_blocks the largest. The network describes any count; these are what it has seen.
  std::vector<int> block_counts;
  int num_blocks = 0;
  std::string tokenizer_bytes;
  std::string network_bytes;
  std::string pairs_bytes;  // pairs.bin after its magic, empty when the directory has none
  bool pairs_with_sizes = false;  // pairs.bin holds pairs of several block counts
  nlohmann::json report;
};
// Reads and checks one (each file against the checksums generator.json records, where it
// records them); throws std::runtime_error naming the file and what is wrong.
GeneratorDir LoadGeneratorDir(const std::string& dir);
// Records in DIR/generator.json the checksum of each of its files (generator.bin, pairs.bin,
// tokenizer.model): export does, so that a shipped generator is checked as it loads.
void RecordGeneratorChecksums(const std::string& dir);

// A generator directory ready to decode: its tokenizer and network.
struct OpenedGenerator {
  std::string dir;
  std::unique_ptr<Tokenizer> tokenizer;
  std::unique_ptr<InstructionGenerator> network;
};
// `path`: a generator directory or a run directory holding generator/, opened to describe
// scenes of num_blocks blocks (any count: no weight depends on it). Throws std::runtime_error
// when it is unreadable.
OpenedGenerator OpenGenerator(const std::string& path, int num_blocks, int max_length);

}  // namespace higher
