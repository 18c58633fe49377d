#include "agent/train.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "agent/distributed.h"
#include "agent/training_run.h"
#include "base/file_util.h"
#include "envs/language.h"

namespace higher {

int64_t EstimateRunBytes(const TrainOptions& options) {
  // Measured on this project's runs (docs/reliability.md, `higher bench memory`): the peak comes
  // when a checkpoint is written (or read on --resume), with the replay buffer and HIGhER's labels
  // held twice, once in place and once serialized.
  constexpr int64_t kMiB = 1 << 20;
  // The process itself: libtorch, MuJoCo and the code; HIGhER adds its generator, checker and
  // their pretraining pairs. Learning adds its batches, gradients and the generator's retraining.
  constexpr int64_t kProcessBytes = 510 * kMiB, kHigherProcessBytes = 560 * kMiB, kLearningBytes = 130 * kMiB;
  // HIGhER's label slots, one per replay episode slot (in place about 160 bytes, serialized 72,
  // and the string's growth), and its labels, about 350 bytes per stored state (2.9 kB per
  // episode of 8 steps), in place and serialized.
  constexpr int64_t kLabelSlotBytes = 320, kLabelBytesPerState = 2 * 350;
  // What the measured peaks scatter by around the sizes above, kept as a margin.
  constexpr double kMargin = 1.05;
  const AgentConfig& c = options.agent;
  const int64_t observation = ObservationSize(options.env.num_blocks), tokens = options.tokenizer.max_length;
  const int64_t world = options.ranks != nullptr ? options.ranks->size() : 1;
  const int64_t capacity = (c.replay_capacity + world - 1) / world, episode_slots = capacity / 2 + 1;
  const int64_t steps = options.steps / world + 1;
  const bool higher = options.relabel == RelabelKind::kHigher, from_data = !options.datasets.empty();
  int64_t bytes = higher ? kHigherProcessBytes : kProcessBytes;
  if (from_data || steps * world > c.learning_starts) bytes += kLearningBytes;
  // The replay buffer, twice: per state its floats, action, reward and episode; per episode slot
  // its instruction ids and bookkeeping (ReplayBuffer::bytes).
  int64_t grows = 2 * (capacity * (observation * 4 + 4 + 4 + 8) + episode_slots * (tokens * 4 + 24));
  // HIGhER's labels; dataset episodes fill the buffer as well as the run's own steps.
  if (higher) grows += episode_slots * kLabelSlotBytes + (from_data ? capacity : std::min(capacity, steps)) * kLabelBytesPerState;
  bytes += static_cast<int64_t>(kMargin * static_cast<double>(grows));
  // The networks beyond the defaults' few megabytes: the blocks network's layers are h x h at most
  // a few times over, the embeddings V x E; online, target, gradients, Adam's two moments and the
  // actor's copy.
  const int64_t h = c.hidden, g = c.gru_hidden, vocabulary = options.tokenizer.vocab_size;
  const int64_t parameters = 8 * h * h + 8 * h * g + vocabulary * c.embedding_dim * 3 + tokens * c.embedding_dim * g;
  bytes += parameters * 4 * 6;
  // The worlds (a MuJoCo model and data each, with their buffers): about a megabyte an env.
  bytes += static_cast<int64_t>(c.num_envs) * kMiB;
  return bytes;
}

void CheckRunMemory(int64_t needed, int64_t available) {
  if (available <= 0 || needed <= available) return;
  auto gib = [](int64_t b) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.1f GiB", static_cast<double>(b) / (1LL << 30));
    return std::string(text);
  };
  throw std::runtime_error("this run needs about " + gib(needed) + " of memory (mostly agent.replay_capacity, " +
                           "agent.hidden and agent.num_envs), more than the " + gib(available) +
                           " this machine has free; lower them (docs/config.md)");
}

int64_t AvailableMemoryBytes() {
  // MemAvailable, and under a cgroup v2 limit what is left of it.
  int64_t available = -1;
  std::ifstream meminfo("/proc/meminfo");
  for (std::string key; meminfo >> key;) {
    int64_t kib = 0;
    meminfo >> kib;
    if (key == "MemAvailable:") available = kib * 1024;
    meminfo.ignore(64, '\n');
  }
  std::ifstream max_file("/sys/fs/cgroup/memory.max"), current_file("/sys/fs/cgroup/memory.current");
  std::string max_text;
  int64_t current = 0;
  if (max_file >> max_text && max_text != "max" && current_file >> current) {
    const int64_t left = std::stoll(max_text) - current;
    if (available < 0 || left < available) available = left;
  }
  return available;
}

namespace {

// A run directory this command made, refused before it held anything to resume (no checkpoint,
// no metrics), goes again with the files the start wrote (#37: a refused start left it behind).
// Only those names are removed, and the folder only when that leaves it empty.
void RemoveUnstartedRun(const std::string& out) {
  namespace fs = std::filesystem;
  std::error_code ignored;
  if (fs::exists(out + "/checkpoint.bin", ignored) || fs::exists(out + "/metrics.jsonl", ignored)) return;
  for (const char* name : {".lock", "config.json", "tokenizer.model", "commands.txt"}) fs::remove(out + "/" + name, ignored);
  fs::remove(out, ignored);  // fails, harmlessly, on a folder that is not empty
}

// A world of several block counts needs a network that reads any count, and a relabel source
// that describes any count (the learned generator describes one).
void CheckMixedWorld(const TrainOptions& options) {
  if (!MixedBlocks(options.env)) return;
  const std::string counts = "env.num_blocks \"" + BlockCountsText(options.env.block_counts) + "\"";
  if (options.agent.state_net != "blocks") {
    throw std::runtime_error(counts + " is a world of several block counts: agent.state_net \"" + options.agent.state_net +
                             "\" reads one; use \"blocks\"");
  }
  // The generator describes any count; its achievement checker reads one count's observation.
  const nlohmann::json generator = options.extra_config.value("generator", nlohmann::json::object());
  for (const char* key : {"checker_abstain", "checker_reward"}) {
    if (options.relabel == RelabelKind::kHigher && generator.value(key, false)) {
      throw std::runtime_error(counts + " is a world of several block counts, and generator." + key +
                               "'s achievement checker reads one count's observation: leave it false, or give one count");
    }
  }
}

// Labeller error needs labels to make wrong.
void CheckRelabelError(const TrainOptions& options) {
  if (options.agent.relabel_error > 0 && options.relabel == RelabelKind::kNone) {
    throw std::runtime_error("agent.relabel_error " + nlohmann::json(options.agent.relabel_error).dump() +
                             " makes relabels wrong, and --relabel none makes none: use --relabel oracle or higher, "
                             "or leave it 0");
  }
}

}  // namespace

nlohmann::json Train(const TrainOptions& options) {
  // Before anything is allocated: a run the machine cannot hold is refused by name.
  CheckRunMemory(EstimateRunBytes(options), AvailableMemoryBytes());
  CheckMixedWorld(options);
  CheckRelabelError(options);
  const bool made_here = !options.resume && !std::filesystem::exists(options.out);
  try {
    TrainingRun run(options);
    return run.Run();
  } catch (...) {
    if (made_here) RemoveUnstartedRun(options.out);
    throw;
  }
}

std::vector<nlohmann::json> ReadMetricsLines(const std::string& run) {
  const std::string path = run + "/metrics.jsonl";
  std::ifstream in(path);
  std::vector<nlohmann::json> lines;
  int number = 0;
  for (std::string line; std::getline(in, line);) {
    ++number;
    if (line.empty()) continue;
    try {
      lines.push_back(nlohmann::json::parse(line));
    } catch (const nlohmann::json::parse_error& e) {
      throw std::runtime_error(path + ":" + std::to_string(number) + ": not JSON (" + e.what() + ")");
    }
  }
  return lines;
}

std::vector<std::pair<std::string, Goal>> ReadInstructionFile(const std::string& path,
                                                              std::vector<std::string>* bad_lines) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open instruction file");
  std::vector<std::pair<std::string, Goal>> instructions;
  std::vector<std::string> bad;
  int line_number = 0;
  std::string line;
  for (size_t length = 0; ReadLineBounded(in, kMaxInstructionLineBytes, &line, &length);) {
    ++line_number;
    if (length > line.size()) {
      bad.push_back(path + ":" + std::to_string(line_number) + ": a line of " + std::to_string(length) +
                    " bytes (expected an instruction of at most " + std::to_string(kMaxInstructionLineBytes) + ")");
      continue;
    }
    if (NormalizeText(line).empty() || line.find_first_not_of(" \t") == line.find('#')) continue;
    const ParseResult parsed = Parse(line);
    if (parsed.ok) {
      instructions.emplace_back(parsed.reading, parsed.goal);
      continue;
    }
    // Every bad line, each with the parser's error and (the first kSuggestedLines, ~20 ms
    // each) the nearest instruction it takes.
    constexpr size_t kSuggestedLines = 20;
    const std::string closest = bad.size() < kSuggestedLines ? ClosestInstruction(line) : "";
    bad.push_back(path + ":" + std::to_string(line_number) + ": " + parsed.error.message +
                  (closest.empty() ? "" : "; did you mean: \"" + closest + "\"?"));
  }
  if (bad_lines != nullptr) {
    *bad_lines = std::move(bad);
    return instructions;
  }
  if (!bad.empty()) throw std::runtime_error(Join(bad, "\n"));
  if (instructions.empty()) throw std::runtime_error(path + ": no instructions");
  return instructions;
}

}  // namespace higher
