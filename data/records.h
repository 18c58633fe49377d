// Dataset records, one JSON object a line (docs/data-format.md):
//   episode ("higher.episode/1"): a scene, an instruction, T actions, T+1 states, the outcome;
//   pair    ("higher.pair/1"):    a start state, an end state, an instruction achieved between.
// Readers stream line by line and reject a bad line with FILE:LINE: what is wrong.
#pragma once

#include <cstdint>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "envs/goal.h"

namespace higher {

constexpr const char* kEpisodeFormat = "higher.episode/1";
constexpr const char* kPairFormat = "higher.pair/1";
// Largest |x| or |y| (metres) a state's block or pusher may have: well past any table a config makes.
constexpr double kMaxRecordCoordinate = 10.0;

// States are written as observation vectors or as named objects (both are read).
enum class StateForm { kVector, kNamed };

struct EpisodeRecord {
  int num_blocks = 0;
  std::vector<Color> colors;     // per block slot
  std::optional<uint64_t> seed;  // the scene seed, when known
  std::string instruction;       // "": unlabelled (play), with no goal, success or achieved list
  std::optional<Goal> goal;      // the structured goal, when known
  std::vector<float> states;     // (T + 1) observation vectors, ObservationSize(num_blocks) each
  std::vector<int> actions;      // T discrete push actions
  bool success = false;
  std::vector<std::string> achieved;  // goals true at the end and false at the start, as text

  int steps() const { return static_cast<int>(actions.size()); }
  const float* state(int t) const { return states.data() + t * ObservationSize(num_blocks); }
};

struct PairRecord {
  int num_blocks = 0;
  std::vector<float> start_state;  // observation vectors
  std::vector<float> end_state;
  std::string instruction;  // "": nothing was achieved between the two states (and no goal)
  std::optional<Goal> goal;
};

struct Record {
  enum class Kind { kEpisode, kPair } kind = Kind::kEpisode;
  EpisodeRecord episode;
  PairRecord pair;
};

// One line of JSON, without the newline.
std::string EpisodeToJson(const EpisodeRecord& episode, StateForm form = StateForm::kVector);
std::string PairToJson(const PairRecord& pair, StateForm form = StateForm::kVector);

// Parses and validates one line. Returns "" or what is wrong with it.
std::string ParseRecord(std::string_view line, Record* record);

// A bad line, named FILE:LINE.
struct DataError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Streams a JSONL file in constant memory (blank lines are skipped). A line longer than
// kMaxLineBytes is a bad line, read past without being held.
class RecordReader {
 public:
  // skip_bad: count and remember bad lines instead of throwing at the first.
  RecordReader(std::string path, bool skip_bad);
  // The next good record; false at the end of the file.
  bool Next(Record* record);

  int line() const { return line_; }
  int64_t skipped() const { return skipped_; }
  // The first kMaxKeptErrors messages of skipped lines, "FILE:LINE: ...".
  const std::vector<std::string>& skipped_errors() const { return skipped_errors_; }
  static constexpr int kMaxKeptErrors = 20;
  // The longest record line read: the longest episode the world makes (5 blocks, 10,000 steps:
  // 10,001 states of 37 numbers) is about 5 MB.
  static constexpr size_t kMaxLineBytes = 16u << 20;
  // Past this a line is taken to have no end, and the file is not read further.
  static constexpr size_t kMaxScanBytes = 4 * kMaxLineBytes;

 private:
  std::string path_;
  bool skip_bad_;
  std::ifstream in_;
  std::string text_;
  int line_ = 0;
  int64_t skipped_ = 0;
  std::vector<std::string> skipped_errors_;
};

// Goals as JSON objects: {"kind": "relation", "subject": "red", "relation": "left_of",
// "reference": "blue"}; region goals name "region" (e.g. "front-left corner") instead.
nlohmann::json GoalToJson(const Goal& goal);
std::string GoalFromJson(const nlohmann::json& json, Goal* goal);  // "" or the problem

}  // namespace higher
