// `higher train`: collection on a VecEnv overlapped with learning, periodic greedy evaluation,
// metrics.jsonl, atomic checkpoints, resume.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "agent/config.h"
#include "agent/replay.h"
#include "envs/config.h"
#include "envs/goal.h"
#include "tokenizer/tokenizer.h"

namespace higher {

enum class RelabelKind { kNone, kOracle, kHigher };

class RankGroup;  // agent/distributed.h

struct TrainOptions {
  EnvConfig env;
  AgentConfig agent;
  TokenizerConfig tokenizer;
  RelabelKind relabel = RelabelKind::kOracle;
  int64_t steps = 300000;  // env steps (with offline: steps of the update schedule, no env)
  uint64_t seed = 0;
  std::string out;         // the run directory
  bool resume = false;
  // The command line that starts or resumes the run, appended to the run's commands.txt with
  // when and where it ran (how to reproduce the run); empty: nothing recorded.
  std::string command;
  // Why this start is a restart of its group (--max-restarts), added to its commands.txt line.
  std::string restart_cause;
  // Training goals given as instruction lines (text, parsed goal); empty: the task sampler.
  std::vector<std::pair<std::string, Goal>> instructions;
  std::vector<std::string> datasets;  // episode JSONL files loaded into the replay buffer
  bool offline = false;
  // A trained agent (a run directory, an exported model or a checkpoint file) whose networks and
  // optimizer a new run starts from, e.g. an offline run continued online; empty: fresh weights.
  std::string from;
  // Further config sections for the run's config.json (e.g. "generator"); the checkpoint keeps
  // only env, agent and tokenizer.
  nlohmann::json extra_config = nlohmann::json::object();
  // The learned relabel source of --relabel higher (instruction_gen builds it; the agent only
  // knows the interface). Its type gets the tokenizer and the buffer, never the oracle.
  std::function<std::unique_ptr<RelabelSource>(const Tokenizer&, const ReplayBuffer&, uint64_t seed)> make_learned_source;
  // Called after every collection step: (env_steps, recent training success); may be empty.
  std::function<void(int64_t, double)> on_step;
  // Called after every evaluation with its metrics line; may be empty.
  std::function<void(const nlohmann::json&)> on_eval;
  // Called with a one-line note the user should see (e.g. what a resume dropped); may be empty.
  std::function<void(const std::string&)> on_message;
  // Checked after every collection step; when it becomes true (e.g. on SIGINT) training writes
  // a checkpoint at once (no evaluation) and returns {"interrupted": true, "env_steps": ...}.
  // --resume continues from there. May be null.
  const std::atomic<bool>* stop = nullptr;
  // Data-parallel training (train --workers, or --rank and --world-size): this process is one
  // rank of the group, with its own envs, replay shard and random streams, and every update's
  // gradient averaged over the ranks. Rank 0 evaluates, writes the run directory and holds every
  // rank's state in its checkpoints; `steps` counts env steps over all ranks. Null: one process.
  RankGroup* ranks = nullptr;
};

// Runs (or resumes) training; returns the last metrics line. Throws std::runtime_error with a
// one-line message on bad inputs (datasets, checkpoints).
nlohmann::json Train(const TrainOptions& options);

// What RUN/config.json holds for a run of these options: the env, agent and tokenizer sections
// and the source's extra keys (e.g. the generator's).
nlohmann::json RunConfigFile(const TrainOptions& options);

// The lines of RUN/metrics.jsonl, one object per evaluation; none when there is no such file.
// Throws std::runtime_error naming FILE:LINE for a line that is not JSON.
std::vector<nlohmann::json> ReadMetricsLines(const std::string& run);

// What a run will hold in memory, roughly (replay buffer, networks with their optimizer, worlds,
// HIGhER's labels), and the check Train makes of it against the machine's free memory (from
// /proc/meminfo and a cgroup limit): throws std::runtime_error naming the keys to lower.
int64_t EstimateRunBytes(const TrainOptions& options);
void CheckRunMemory(int64_t needed, int64_t available);
int64_t AvailableMemoryBytes();  // -1 when unknown

// Reads an instruction file, one a line (blank lines and # comments skipped), as (what the
// agent reads, goal) pairs. A line that does not parse is reported as FILE:LINE, the parser's
// error and the nearest instruction: into *bad_lines when given (the other lines are returned),
// otherwise all of them in one std::runtime_error.
std::vector<std::pair<std::string, Goal>> ReadInstructionFile(const std::string& path,
                                                              std::vector<std::string>* bad_lines = nullptr);

}  // namespace higher
