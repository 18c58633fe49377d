// The generator outside a run: pairs from dataset files, training, a validation report that
// the oracle scores, and the generator directory (network, tokenizer, config, report).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "envs/config.h"
#include "instruction_gen/config.h"
#include "instruction_gen/models.h"
#include "tokenizer/tokenizer.h"

namespace higher {

// The goal kind a text names, from the grammar alone (the pairs' `kinds`); -1 when it does not parse.
int KindOfText(const std::string& text);

// Pairs from pair records and from successful episode records (start, end, instruction), and
// from episode records' "achieved" lists. Throws DataError (FILE:LINE) on a bad line or one
// made for another number of blocks; stops after max_pairs (0: no limit).
PairSet ReadPairs(const std::vector<std::string>& paths, const Tokenizer& tokenizer, int num_blocks, int max_pairs = 0);

struct GeneratorReport {
  int pairs = 0;                   // validation pairs
  double token_accuracy = 0;       // teacher-forced next-token accuracy
  double exact_match = 0;          // decoded text equal to the record's text
  double oracle_precision = 0;     // decoded text parses, holds at the end and not at the start
  int beam_width = 1;
  // By the goal kind the generated text names ("unparsed" when it does not parse).
  std::vector<std::pair<std::string, std::pair<int, double>>> by_kind;  // kind -> (count, precision)
  nlohmann::json ToJson() const;
};

// Epochs over the pairs in shuffled batches; on_epoch(epoch, loss) after each, may be empty.
void TrainGeneratorOffline(InstructionGenerator* generator, const PairSet& pairs, int epochs, int batch_size,
                           uint64_t seed, const std::function<void(int, double)>& on_epoch);

// Decodes greedily (beam_width 1) or takes the best of beam_width beams.
GeneratorReport EvaluateGenerator(const InstructionGenerator& generator, const PairSet& pairs,
                                  const Tokenizer& tokenizer, const EnvConfig& env, int beam_width = 1);

// A generator directory: generator.bin, tokenizer.model, generator.json (written atomically).
void SaveGeneratorDir(const std::string& dir, const GeneratorConfig& config, const EnvConfig& env,
                      const Tokenizer& tokenizer, const InstructionGenerator& generator, const nlohmann::json& report);

struct GeneratorDir {
  GeneratorConfig config;
  int num_blocks = 0;
  std::string tokenizer_bytes;
  std::string network_bytes;
  nlohmann::json report;
};
// Reads and checks one; throws std::runtime_error naming the file and what is wrong.
GeneratorDir LoadGeneratorDir(const std::string& dir);

// A generator directory ready to decode: its tokenizer and network.
struct OpenedGenerator {
  std::string dir;
  std::unique_ptr<Tokenizer> tokenizer;
  std::unique_ptr<InstructionGenerator> network;
};
// `path`: a generator directory or a run directory holding generator/. Throws
// std::runtime_error when it is made for another number of blocks, or is unreadable.
OpenedGenerator OpenGenerator(const std::string& path, int num_blocks, int max_length);

}  // namespace higher
