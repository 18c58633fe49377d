// The two learned models of hindsight generation, behind torch-free headers (torch stays in
// models.cc): the instruction generator, (start, state) -> instruction tokens, and the
// achievement checker, (start, state, instruction) -> probability that it was achieved.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "instruction_gen/config.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// Training pairs as plain arrays: the instruction achieved between a start and an end state.
// Pairs of several block counts share one set: a row holds observation_size floats (the largest
// count's), and a pair of fewer blocks fills the start of its row, its own size in `sizes`.
struct PairSet {
  int observation_size = 0;  // floats per row: the largest observation a row holds
  int token_length = 0;
  std::vector<float> starts, ends;  // size x observation_size
  std::vector<int32_t> tokens;      // size x token_length, BOS ... EOS then padding
  std::vector<int32_t> counts;      // ids before padding
  std::vector<int8_t> kinds;        // the instruction's goal kind (from the grammar), -1 unknown
  // Per row its observation's size: empty until a row smaller than observation_size is added.
  std::vector<int16_t> sizes;

  PairSet(int obs_size, int tokens_per_row) : observation_size(obs_size), token_length(tokens_per_row) {}
  int size() const { return static_cast<int>(counts.size()); }
  // A pair whose states have `row_size` floats (0: observation_size); a larger one throws.
  void Add(const float* start, const float* end, const int32_t* ids, int count, int kind, int row_size = 0);
  void AddRow(const PairSet& other, int i) {
    Add(other.start(i), other.end(i), other.ids(i), other.counts[i], other.kinds[i], other.row_size(i));
  }
  void EraseFront(int n);  // drops the n oldest pairs
  int row_size(int i) const { return sizes.empty() ? observation_size : sizes[i]; }
  const float* start(int i) const { return starts.data() + static_cast<size_t>(i) * observation_size; }
  const float* end(int i) const { return ends.data() + static_cast<size_t>(i) * observation_size; }
  const int32_t* ids(int i) const { return tokens.data() + static_cast<size_t>(i) * token_length; }
};

// `rows` of a set grouped by their observation size, in order of first appearance, each group in
// the rows' order: a forward runs on the rows of one block count.
std::vector<std::vector<int>> RowsBySize(const PairSet& pairs, const std::vector<int>& rows);

// Decoded descriptions for n rows, `per_row` each: padded ids, their counts, log-probabilities.
// The goal decoder also gives the goal it wrote (GoalIndex; -1 for "nothing"), so a caller need
// not parse its own text back; the token decoders leave `goals` empty.
struct Descriptions {
  int rows = 0, per_row = 0, token_length = 0;
  std::vector<int32_t> tokens;   // rows x per_row x token_length
  std::vector<int32_t> counts;   // rows x per_row
  std::vector<float> log_probs;  // rows x per_row
  std::vector<int32_t> goals;    // rows x per_row, or empty
  const int32_t* ids(int row, int k) const {
    return tokens.data() + (static_cast<size_t>(row) * per_row + k) * token_length;
  }
  int count(int row, int k) const { return counts[static_cast<size_t>(row) * per_row + k]; }
  float log_prob(int row, int k) const { return log_probs[static_cast<size_t>(row) * per_row + k]; }
};

class InstructionGenerator {
 public:
  InstructionGenerator(const GeneratorConfig& config, int observation_size, int vocab_size, int token_length,
                       uint64_t seed);
  ~InstructionGenerator();
  InstructionGenerator(const InstructionGenerator&) = delete;
  InstructionGenerator& operator=(const InstructionGenerator&) = delete;

  // The run's tokenizer (it must outlive the generator). With augment_colours, its colour words:
  // every training row gets a random permutation of the colours, applied alike to the one-hot
  // colours of its states and to the colour words of its instruction. For the goal decoder, the
  // language it reads its targets in and writes its goals in; it needs it before training or
  // decoding.
  void SetTokenizer(const Tokenizer& tokenizer);
  // One teacher-forced cross-entropy Adam step on the given pair rows, of any block counts (each
  // count's rows run through the network apart, their losses weighed together); returns the loss.
  float TrainStep(const PairSet& pairs, const std::vector<int>& rows);
  // Share of next tokens (EOS included, padding not) predicted right under teacher forcing; for
  // the goal decoder, the share of rows whose best goal is the row's instruction.
  double TokenAccuracy(const PairSet& pairs, const std::vector<int>& rows) const;

  // Decoding of n (start, state) rows of row_size floats each (0: the observation size the
  // generator was made for; any block count's will do, as no weight depends on the count); every
  // description ends with EOS within token_length ids.
  Descriptions Greedy(const float* starts, const float* states, int n, int row_size = 0) const;
  // The `keep` best of `width` beams per row, best first.
  Descriptions Beam(const float* starts, const float* states, int n, int width, int keep, int row_size = 0) const;
  // `samples` independent draws per row from the decoder's distribution.
  Descriptions Sample(const float* starts, const float* states, int n, int samples, uint64_t seed,
                      int row_size = 0) const;

  // Network and optimizer as bytes (a torch archive), and back; Deserialize checks shapes.
  std::string Serialize() const;
  void Deserialize(const std::string& bytes);  // throws std::runtime_error
  // The colour augmentation's random stream (not in Serialize, whose bytes generator.bin holds),
  // for a resumed run to go on exactly.
  std::string AugmentState() const;
  void SetAugmentState(const std::string& state);  // throws std::runtime_error
  int64_t steps() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class AchievementChecker {
 public:
  AchievementChecker(const GeneratorConfig& config, int observation_size, int vocab_size, int token_length,
                     uint64_t seed);
  ~AchievementChecker();
  AchievementChecker(const AchievementChecker&) = delete;
  AchievementChecker& operator=(const AchievementChecker&) = delete;

  // One binary cross-entropy Adam step on n examples (labels 0 or 1); returns the loss.
  float TrainStep(const float* starts, const float* states, const int32_t* tokens, const float* labels, int n);
  // Probabilities that each row's instruction was achieved at its state.
  void Probabilities(const float* starts, const float* states, const int32_t* tokens, int n, float* out) const;

  std::string Serialize() const;
  void Deserialize(const std::string& bytes);  // throws std::runtime_error

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace higher
