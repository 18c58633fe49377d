// The `higher` subcommands. Each takes its parsed options and returns the exit code.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace higher {

struct SceneOptions {
  std::string config;
  bool xml = false;
};
int RunScene(const SceneOptions& options);

struct RenderOptions {
  std::string config;
  uint64_t seed = 0;
  std::string out;
  std::string instruction;  // empty: the scene's sampled task
  int width = 640;
  int height = 480;
};
int RunRender(const RenderOptions& options);

struct OracleOptions {
  std::string config;
  uint64_t seed = 0;
  std::string instruction;  // for check
  bool json = false;
};
int RunOracleDescribe(const OracleOptions& options);
// Exit 0: the instruction holds in the scene; 1: it does not; 2: it does not parse.
int RunOracleCheck(const OracleOptions& options);

struct BenchOptions {
  std::string config;
  uint64_t seed = 0;
  int episodes = 1000;   // bench random: per goal kind
  double seconds = 2.0;  // bench env: time per measured round
  int rounds = 5;        // bench env: alternating rounds; medians are reported
  bool json = false;
};
int RunBenchRandom(const BenchOptions& options);
int RunBenchEnv(const BenchOptions& options);

}  // namespace higher

namespace higher {

struct TokenizerOptions {
  std::string corpus;        // train: a text file, one sentence a line
  bool from_grammar = false; // train: every training phrasing of every goal
  int vocab_size = 128;
  std::string model_type = "bpe";
  std::string out;           // train: model path
  std::string model;         // encode: model path
  std::string text;          // encode
  int max_length = 24;
};
int RunTokenizerTrain(const TokenizerOptions& options);
int RunTokenizerEncode(const TokenizerOptions& options);

struct DataOptions {
  std::string config;
  int episodes = 1000;
  std::string policy = "random";
  uint64_t seed = 0;
  std::string split = "train";
  std::string phrasing = "train";
  std::string out;
  bool pairs = false;
  bool named_states = false;
  std::string file;  // check
  bool skip_bad = false;
  bool json = false;
};
int RunDataGenerate(const DataOptions& options);
int RunDataCheck(const DataOptions& options);

}  // namespace higher

namespace higher {

struct TrainCommandOptions {
  std::string config;
  std::string relabel = "oracle";
  int64_t steps = 300000;
  uint64_t seed = 0;
  std::string out;
  bool resume = false;
  std::string instructions;
  std::vector<std::string> datasets;
  bool offline = false;
};
int RunTrain(const TrainCommandOptions& options);

struct BenchLearnOptions {
  std::string config;
  int64_t steps = 300000;
  uint64_t seed = 0;
  std::string out = "runs/bench_learn";
  bool json = false;
};
int RunBenchLearn(const BenchLearnOptions& options);

}  // namespace higher
