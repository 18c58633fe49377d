// The `higher` subcommands. Each takes its parsed options and returns the exit code.
#pragma once

#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

namespace higher {

struct SceneOptions {
  std::string config;
  int blocks = 0;  // --blocks: the world's block count (0: the config's)
  bool xml = false;
};
int RunScene(const SceneOptions& options);

struct RenderOptions {
  std::string config;
  int blocks = 0;  // --blocks: the world's block count (0: the config's)
  uint64_t seed = 0;
  std::string out;
  std::string instruction;  // empty: the scene's sampled task
  int width = 640;
  int height = 480;
};
int RunRender(const RenderOptions& options);

struct OracleOptions {
  std::string config;
  int blocks = 0;  // --blocks: the world's block count (0: the config's)
  uint64_t seed = 0;
  std::string instruction;  // for check
  bool json = false;
};
int RunOracleDescribe(const OracleOptions& options);
// Exit 0: the instruction holds in the scene; 1: it does not; 2: it does not parse.
int RunOracleCheck(const OracleOptions& options);

struct BenchOptions {
  std::string config;
  int blocks = 0;  // --blocks: the world's block count (0: the config's)
  uint64_t seed = 0;
  int episodes = 1000;   // bench random: per goal kind
  double seconds = 2.0;  // bench env: time per measured round
  int rounds = 5;        // bench env: alternating rounds; medians are reported
  bool json = false;
};
int RunBenchRandom(const BenchOptions& options);
int RunBenchEnv(const BenchOptions& options);

struct BenchAllOptions {
  std::string config;
  std::vector<std::string> overrides;
  uint64_t seed = 0;
  double seconds = 1.0;     // per measured round of the env loops
  int rounds = 5;           // alternating rounds; medians are reported
  int64_t train_steps = 10000;  // end to end: env steps per training run
  int train_rounds = 1;     // end to end: runs per mode (serial, actor thread)
  bool json = false;
};
int RunBenchAll(const BenchAllOptions& options);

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
  int blocks = 0;  // --blocks: the world's block count (0: the config's)
  int episodes = 1000;
  std::string policy = "random";
  uint64_t seed = 0;
  std::string split = "train";
  std::string phrasing = "train";
  std::string out;
  bool pairs = false;
  std::vector<std::string> prefer;  // goal kind names, first preferred first
  bool named_states = false;
  bool spans = false;  // with pairs: from a random span of each episode
  bool unlabelled = false;  // episodes with no instruction (play data)
  std::string file;  // check, label: the dataset read
  std::string generator;  // label: the generator directory
  double min_probability = 0.15;  // label
  std::string minari;             // export: the Minari dataset directory written
  std::string dataset_id = "higher/blocks-v0";  // export: Minari's dataset id
  bool skip_bad = false;
  bool json = false;
};
int RunDataGenerate(const DataOptions& options);
int RunDataCheck(const DataOptions& options);
int RunDataLabel(const DataOptions& options);
int RunDataExport(const DataOptions& options);
int RunDataImport(const DataOptions& options);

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
  std::string from;                    // a trained agent whose networks the new run starts from
  std::vector<std::string> overrides;  // --set section.key=value
  std::string generator;               // a pretrained generator directory
  // Data-parallel training: --workers N ranks of this command on this machine, or this process
  // as one rank of a group that may span machines (--rank, --world-size, --master, or the
  // environment's RANK, WORLD_SIZE, MASTER_ADDR and MASTER_PORT, as torchrun names them).
  int workers = 0;
  int rank = -1;
  int world_size = 0;
  std::string master;        // HOST:PORT of rank 0
  double rank_timeout = 30;  // seconds a collective waits for the other ranks
  int max_restarts = 0;      // restarts of the group from its last checkpoint (--workers, or ranks by hand)
  // Whether --seed and --relabel were given: a resume takes the run's where they were not.
  bool seed_given = false;
  bool relabel_given = false;
};
int RunTrain(const TrainCommandOptions& options);
// train --workers N: starts N ranks of this same command line over loopback and waits for them.
int RunWorkers(const TrainCommandOptions& options);
// The command line `train --workers` was given, which it passes to its ranks in this environment
// variable so that rank 0 records it in the run's commands.txt (and not its own rank arguments).
constexpr const char* kLaunchCommandVariable = "HIGHER_LAUNCH_COMMAND";
// Why `train --workers --max-restarts` restarted the group, for the run's commands.txt.
constexpr const char* kRestartCauseVariable = "HIGHER_RESTART_CAUSE";
// "restart R of K after WHAT": how a restart of a group is said and recorded (R counts from 1).
std::string RestartCause(int restart, int max_restarts, const std::string& what);

struct BenchLearnOptions {
  std::string config;
  int64_t steps = 300000;
  uint64_t seed = 0;
  std::string out = "runs/bench_learn";
  bool json = false;
};
int RunBenchLearn(const BenchLearnOptions& options);

struct GeneratorCommandOptions {
  std::string config;
  std::vector<std::string> overrides;
  std::vector<std::string> data;        // pair or episode JSONL files
  std::vector<std::string> validation;  // held-out records (default: every tenth pair of data)
  int max_pairs = 0;                    // train on the first N pairs only (0: all)
  int rehearsal_pairs = 0;              // pairs.bin keeps N training pairs, evenly spread (0: all)
  std::string from;                     // start from this generator directory's network
  int epochs = 30;                      // 0 with `from`: only the report
  int beam = 1;                         // report: greedy (1) or the best of this many beams
  uint64_t seed = 0;
  std::string out;
  bool json = false;
};
int RunTrainGenerator(const GeneratorCommandOptions& options);

struct DescribeOptions {
  std::string config;
  int blocks = 0;  // --blocks: the world's block count (0: the config's)
  std::string run;  // a run directory (its generator/) or a generator directory
  uint64_t seed = 0;
  int top = 3;
  bool json = false;
};
int RunDescribe(const DescribeOptions& options);

struct BenchCompareOptions {
  std::string config;
  std::vector<std::string> overrides;
  int64_t steps = 100000;
  std::vector<uint64_t> seeds = {0, 1, 2};
  std::vector<std::string> variants = {"none", "oracle", "higher"};
  std::string generator;  // the pretrained generator of the "higher-pretrained" variant
  std::string out = "runs/compare";
  std::string report;  // default: OUT/compare.json
  bool json = false;
};
// The names of bench compare's variants, comma-separated (for its --help).
std::string BenchCompareVariantNames();
int RunBenchCompare(const BenchCompareOptions& options);

struct AgentRunOptions {
  std::string run;          // a run directory, an exported model directory or a checkpoint file
  std::string instruction;
  uint64_t seed = 0;        // the first scene tried
  int max_steps = 0;        // pushes allowed (0: the run's env.max_steps)
  int blocks = 0;           // blocks in the scene (0: as trained)
  std::string render;       // a GIF path, or ""
  std::string render_size = "320x240";  // the GIF's frame, WxH
  bool json = false;
};
// Exit 0: the instruction was achieved; 1: it was not; 2: it does not parse.
int RunAgentCommand(const AgentRunOptions& options);

struct ShellOptions {
  std::string run;
  uint64_t seed = 0;
  int blocks = 0;  // blocks in the scene (0: as trained)
};
int RunShell(const ShellOptions& options);

struct EvalOptions {
  std::string run;
  int episodes = 300;           // per split
  int blocks = 0;               // blocks in the scenes (0: as trained)
  std::string split = "all";    // train, heldout-goals, heldout-phrasings, parse-only or all
  std::string instructions;     // a file of instruction lines instead of the splits
  bool skip_bad = false;        // evaluate the lines that parse, after reporting the others
  std::string out;              // where eval.json and eval.md go (default: beside the checkpoint)
  std::string render_failures;  // a folder for GIFs of failed episodes, or ""
  std::string render_size = "320x240";  // their frame, WxH
  int max_failures = 10;
  bool json = false;
};
int RunEval(const EvalOptions& options);

struct ExportOptions {
  std::string run;
  std::string out;
};
int RunExport(const ExportOptions& options);

struct CompareRunsOptions {
  std::vector<std::string> runs;
  std::string metric = "success_heldout_by_kind.relation";  // a dotted path into metrics.jsonl lines
  bool json = false;
};
int RunCompareRuns(const CompareRunsOptions& options);

struct PlotOptions {
  std::vector<std::string> runs;
  std::string out = "curves.png";
  std::string metric = "success_heldout_by_kind.relation";
  std::string title;  // default: the metric
  bool by_kind = false;  // one curve per kind: METRIC_by_kind.KIND
  bool json = false;     // print the points as JSON instead of drawing
  std::ostream* messages = &std::cout;  // where "wrote FILE" goes
};
int RunPlot(const PlotOptions& options);

// A few greedy held-out episodes of a trained agent, filmed as GIFs into dir (320x240): the
// first `successes` successes and `failures` failures among 60 episodes. For the report page.
struct FilmedEpisode {
  std::string file;         // in dir
  std::string instruction;  // as the agent read it
  bool success = false;
};
std::vector<FilmedEpisode> FilmSampleEpisodes(const std::string& run, const std::string& dir, int successes, int failures);

struct ReportOptions {
  std::vector<std::string> runs;
  std::string out;  // the page's folder: index.html and its images
  std::ostream* messages = &std::cout;  // where "wrote FILE" goes, for the page and each image
};
// One HTML page of the runs (no network, no scripts): curves, the last evaluation, a few episode
// GIFs of the first run's agent, its config.
int RunReport(const ReportOptions& options);

}  // namespace higher
