#include "data/records.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <set>

#include "envs/language.h"
#include "base/file_util.h"
#include "base/text_util.h"

namespace higher {
namespace {

// A float as the double with its shortest decimal form, so 0.1f is written "0.1" and reads
// back as exactly 0.1f.
double Shortest(float value) {
  char text[32];
  const auto result = std::to_chars(text, text + sizeof(text), value);
  *result.ptr = '\0';
  return std::strtod(text, nullptr);
}

nlohmann::json StateToJson(const float* observation, int num_blocks, StateForm form) {
  if (form == StateForm::kVector) {
    nlohmann::json vector = nlohmann::json::array();
    for (int i = 0; i < ObservationSize(num_blocks); ++i) vector.push_back(Shortest(observation[i]));
    return vector;
  }
  WorldState state;
  DecodeObservation(observation, num_blocks, &state);
  nlohmann::json blocks = nlohmann::json::array();
  for (int slot = 0; slot < num_blocks; ++slot) {
    blocks.push_back({{"color", ColorName(state.colors[slot])},
                      {"x", Shortest(static_cast<float>(state.positions[slot].x()))},
                      {"y", Shortest(static_cast<float>(state.positions[slot].y()))}});
  }
  return {{"blocks", blocks},
          {"pusher", {{"x", Shortest(static_cast<float>(state.pusher.x()))},
                      {"y", Shortest(static_cast<float>(state.pusher.y()))}}}};
}

// Checks that an object has only the given keys; "" or the problem.
std::string OnlyKeys(const nlohmann::json& object, const std::set<std::string>& keys,
                     const std::string& where) {
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (keys.count(it.key()) == 0) {
      std::string valid;
      for (const std::string& key : keys) valid += (valid.empty() ? "" : ", ") + key;
      return where + "unknown key " + Quoted(it.key()) + " (expected " + valid + ")";
    }
  }
  return "";
}

std::string ReadNumber(const nlohmann::json& value, const std::string& where, float* out) {
  if (!value.is_number()) return where + ": expected a finite number, got " + value.dump();
  const double number = value.get<double>();
  if (!std::isfinite(number) || std::abs(number) > 1e30) {
    return where + ": expected a finite number, got " + value.dump();
  }
  *out = static_cast<float>(number);
  return "";
}

std::string ReadColor(const nlohmann::json& value, const std::string& where, Color* color) {
  if (!value.is_string() || !ColorFromName(value.get<std::string>(), color)) {
    return where + ": unknown colour " + value.dump() +
           " (expected red, green, blue, yellow or purple)";
  }
  return "";
}

// A state in vector form, 7 n + 2 numbers, into *observation. *num_blocks 0: take it from the
// state's size.
std::string ReadVectorState(const nlohmann::json& json, const std::string& where, int* num_blocks,
                            std::vector<float>* observation) {
  const int size = static_cast<int>(json.size());
  const int inferred = (size - 2) / kFloatsPerBlock;
  const int n = *num_blocks > 0 ? *num_blocks : inferred;
  if (size != ObservationSize(n) || n < 2 || n > kMaxBlocks) {
    return where + ": expected " +
           (*num_blocks > 0 ? std::to_string(ObservationSize(n))
                            : std::string("7 * num_blocks + 2 (num_blocks 2 to 5)")) +
           " numbers, got " + std::to_string(size);
  }
  observation->resize(size);
  for (int i = 0; i < size; ++i) {
    if (std::string error = ReadNumber(json[i], where + "[" + std::to_string(i) + "]", &(*observation)[i]);
        !error.empty()) {
      return error;
    }
  }
  *num_blocks = n;
  return "";
}

// A state in named form, {"blocks": [{"color", "x", "y"}...], "pusher": {"x", "y"}}, into
// *observation. *num_blocks 0: take it from the blocks.
std::string ReadNamedState(const nlohmann::json& json, const std::string& where, int* num_blocks,
                           std::vector<float>* observation) {
  if (std::string error = OnlyKeys(json, {"blocks", "pusher"}, where + ": "); !error.empty()) return error;
  const auto blocks = json.find("blocks");
  if (blocks == json.end() || !blocks->is_array()) return where + ": expected \"blocks\": [...]";
  const int n = static_cast<int>(blocks->size());
  if (n < 2 || n > kMaxBlocks || (*num_blocks > 0 && n != *num_blocks)) {
    return where + ".blocks: expected " +
           (*num_blocks > 0 ? std::to_string(*num_blocks) : std::string("2 to 5")) +
           " blocks, got " + std::to_string(n);
  }
  WorldState state;
  state.num_blocks = n;
  for (int slot = 0; slot < n; ++slot) {
    const nlohmann::json& block = (*blocks)[slot];
    const std::string at = where + ".blocks[" + std::to_string(slot) + "]";
    if (!block.is_object()) return at + ": expected {\"color\", \"x\", \"y\"}";
    if (std::string error = OnlyKeys(block, {"color", "x", "y"}, at + ": "); !error.empty()) return error;
    if (!block.contains("color") || !block.contains("x") || !block.contains("y")) {
      return at + ": expected {\"color\", \"x\", \"y\"}";
    }
    float x, y;
    std::string error = ReadColor(block["color"], at + ".color", &state.colors[slot]);
    if (error.empty()) error = ReadNumber(block["x"], at + ".x", &x);
    if (error.empty()) error = ReadNumber(block["y"], at + ".y", &y);
    if (!error.empty()) return error;
    state.positions[slot] = {x, y};
  }
  if (const auto pusher = json.find("pusher"); pusher != json.end()) {
    if (!pusher->is_object() || !pusher->contains("x") || !pusher->contains("y")) {
      return where + ".pusher: expected {\"x\", \"y\"}";
    }
    float x, y;
    std::string error = ReadNumber((*pusher)["x"], where + ".pusher.x", &x);
    if (error.empty()) error = ReadNumber((*pusher)["y"], where + ".pusher.y", &y);
    if (!error.empty()) return error;
    state.pusher = {x, y};
  }
  observation->resize(ObservationSize(n));
  EncodeObservation(state, observation->data());
  *num_blocks = n;
  return "";
}

// A read observation's colours must be one-hot and distinct and agree with the scene's
// (*colors empty: they are taken), and its positions on a table.
std::string CheckState(const std::vector<float>& observation, const std::string& where, int num_blocks,
                       std::vector<Color>* colors) {
  // The colours must be one-hot and distinct, and agree with the scene's.
  WorldState decoded;
  if (std::string error = DecodeObservation(observation.data(), num_blocks, &decoded); !error.empty()) {
    return where + ": " + error;
  }
  // Positions on a table: a block 10^6 m away is a unit or writer error, not a scene.
  for (int slot = 0; slot <= num_blocks; ++slot) {
    const bool pusher = slot == num_blocks;
    const Eigen::Vector2d p = pusher ? decoded.pusher : decoded.positions[slot];
    if (std::abs(p.x()) > kMaxRecordCoordinate || std::abs(p.y()) > kMaxRecordCoordinate) {
      char position[96];
      std::snprintf(position, sizeof(position), "(%g, %g) m", p.x(), p.y());
      return where + ": " + (pusher ? std::string("the pusher") : "block " + std::to_string(slot)) + " is at " +
             position + ", off any table (expected |x| and |y| of at most " +
             std::to_string(static_cast<int>(kMaxRecordCoordinate)) + " m)";
    }
  }
  if (colors->empty()) {
    colors->assign(decoded.colors.begin(), decoded.colors.begin() + num_blocks);
  } else {
    for (int slot = 0; slot < num_blocks; ++slot) {
      if (decoded.colors[slot] != (*colors)[slot]) {
        return where + ": block " + std::to_string(slot) + " is " + ColorName(decoded.colors[slot]) +
               ", the scene says " + ColorName((*colors)[slot]);
      }
    }
  }
  return "";
}

// A state in either form into an observation vector. num_blocks 0: take it from the state.
// colors empty: take them from the state; else they must match.
std::string ReadState(const nlohmann::json& json, const std::string& where, int* num_blocks,
                      std::vector<Color>* colors, std::vector<float>* out) {
  std::vector<float> observation;
  std::string error;
  if (json.is_array()) {
    error = ReadVectorState(json, where, num_blocks, &observation);
  } else if (json.is_object()) {
    error = ReadNamedState(json, where, num_blocks, &observation);
  } else {
    return where + ": expected a state (an array of numbers or {\"blocks\": ...}), got " +
           std::string(json.type_name());
  }
  if (error.empty()) error = CheckState(observation, where, *num_blocks, colors);
  if (!error.empty()) return error;
  out->insert(out->end(), observation.begin(), observation.end());
  return "";
}

// The record's instruction must parse, and a given goal must be the one it says. An empty
// instruction names no goal; `empty_means` says what it is in this kind of record.
std::string ReadInstruction(const nlohmann::json& object, const std::string& empty_means, std::string* instruction,
                            std::optional<Goal>* goal) {
  const auto text = object.find("instruction");
  if (text == object.end() || !text->is_string()) return "expected \"instruction\": a string";
  *instruction = text->get<std::string>();
  if (instruction->empty()) {
    const auto given = object.find("goal");
    return given != object.end() && !given->is_null() ? "goal: " + empty_means + " names no goal" : "";
  }
  const ParseResult parsed = Parse(*instruction);
  if (!parsed.ok) return "instruction: " + parsed.error.message;
  if (const auto given = object.find("goal"); given != object.end() && !given->is_null()) {
    Goal structured;
    if (std::string error = GoalFromJson(*given, &structured); !error.empty()) return "goal: " + error;
    if (structured != parsed.goal) {
      return "goal " + GoalKey(structured) + " disagrees with the instruction (" +
             GoalKey(parsed.goal) + ")";
    }
  }
  *goal = parsed.goal;
  return "";
}

// The episode's "scene": its block count, colours and seed.
std::string ParseEpisodeScene(const nlohmann::json& json, EpisodeRecord* episode) {
  const auto scene = json.find("scene");
  if (scene == json.end() || !scene->is_object()) return "expected \"scene\": {\"num_blocks\", \"colors\", \"seed\"}";
  if (std::string error = OnlyKeys(*scene, {"num_blocks", "colors", "seed"}, "scene: "); !error.empty()) return error;
  const auto blocks = scene->find("num_blocks");
  if (blocks == scene->end() || !blocks->is_number_integer() || blocks->get<int64_t>() < 2 ||
      blocks->get<int64_t>() > kMaxBlocks) {
    return "scene.num_blocks: expected an integer from 2 to 5";
  }
  episode->num_blocks = blocks->get<int>();
  const auto colors = scene->find("colors");
  if (colors == scene->end() || !colors->is_array() ||
      static_cast<int>(colors->size()) != episode->num_blocks) {
    return "scene.colors: expected " + std::to_string(episode->num_blocks) + " colour names";
  }
  for (size_t i = 0; i < colors->size(); ++i) {
    Color color;
    if (std::string error = ReadColor((*colors)[i], "scene.colors[" + std::to_string(i) + "]", &color);
        !error.empty()) {
      return error;
    }
    if (std::find(episode->colors.begin(), episode->colors.end(), color) != episode->colors.end()) {
      return "scene.colors: " + std::string(ColorName(color)) + " repeated";
    }
    episode->colors.push_back(color);
  }
  if (const auto seed = scene->find("seed"); seed != scene->end()) {
    if (!seed->is_number_unsigned()) return "scene.seed: expected an unsigned integer";
    episode->seed = seed->get<uint64_t>();
  }
  return "";
}

// The episode's actions, then its T + 1 states.
std::string ParseEpisodeSteps(const nlohmann::json& json, EpisodeRecord* episode) {
  const auto actions = json.find("actions");
  if (actions == json.end() || !actions->is_array()) return "expected \"actions\": [...]";
  const int num_actions = episode->num_blocks * 8;
  for (size_t t = 0; t < actions->size(); ++t) {
    const nlohmann::json& action = (*actions)[t];
    if (!action.is_number_integer() || action.get<int64_t>() < 0 || action.get<int64_t>() >= num_actions) {
      return "actions[" + std::to_string(t) + "]: expected an integer from 0 to " +
             std::to_string(num_actions - 1) + ", got " + action.dump();
    }
    episode->actions.push_back(action.get<int>());
  }
  const auto states = json.find("states");
  if (states == json.end() || !states->is_array()) return "expected \"states\": [...]";
  if (states->size() != actions->size() + 1) {
    return "states: expected " + std::to_string(actions->size() + 1) + " states (one more than actions), got " +
           std::to_string(states->size());
  }
  episode->states.reserve(states->size() * ObservationSize(episode->num_blocks));
  for (size_t t = 0; t < states->size(); ++t) {
    if (std::string error = ReadState((*states)[t], "states[" + std::to_string(t) + "]",
                                      &episode->num_blocks, &episode->colors, &episode->states);
        !error.empty()) {
      return error;
    }
  }
  return "";
}

// Whether it succeeded, and what it achieved; an unlabelled episode succeeds at nothing.
std::string ParseEpisodeOutcome(const nlohmann::json& json, bool unlabelled, EpisodeRecord* episode) {
  const auto success = json.find("success");
  if (success == json.end() || !success->is_boolean()) return "expected \"success\": true or false";
  episode->success = success->get<bool>();
  if (unlabelled && episode->success) return "success: an unlabelled episode (empty instruction) has nothing to succeed at";
  if (const auto achieved = json.find("achieved"); achieved != json.end()) {
    if (!achieved->is_array()) return "achieved: expected an array of instructions";
    for (size_t i = 0; i < achieved->size(); ++i) {
      const nlohmann::json& text = (*achieved)[i];
      const std::string where = "achieved[" + std::to_string(i) + "]";
      if (!text.is_string()) return where + ": expected a string";
      const ParseResult parsed = Parse(text.get<std::string>());
      if (!parsed.ok) return where + ": " + parsed.error.message;
      episode->achieved.push_back(text.get<std::string>());
    }
  }
  return "";
}

std::string ParseEpisode(const nlohmann::json& json, EpisodeRecord* episode) {
  *episode = EpisodeRecord();
  if (std::string error = OnlyKeys(json, {"format", "scene", "instruction", "goal", "states", "actions",
                                          "success", "achieved"}, "");
      !error.empty()) {
    return error;
  }
  if (std::string error = ParseEpisodeScene(json, episode); !error.empty()) return error;
  // An empty instruction: an unlabelled episode (play), which names no goal and succeeds at nothing.
  if (std::string error =
          ReadInstruction(json, "an unlabelled episode (empty instruction)", &episode->instruction, &episode->goal);
      !error.empty()) {
    return error;
  }
  const bool unlabelled = episode->instruction.empty();
  if (std::string error = ParseEpisodeSteps(json, episode); !error.empty()) return error;
  return ParseEpisodeOutcome(json, unlabelled, episode);
}

std::string ParsePair(const nlohmann::json& json, PairRecord* pair) {
  *pair = PairRecord();
  if (std::string error = OnlyKeys(json, {"format", "start_state", "end_state", "instruction", "goal"}, "");
      !error.empty()) {
    return error;
  }
  // An empty instruction says that nothing was achieved between the two states.
  if (std::string error = ReadInstruction(json, "an empty instruction (nothing achieved)", &pair->instruction, &pair->goal);
      !error.empty()) {
    return error;
  }
  std::vector<Color> colors;
  for (const char* key : {"start_state", "end_state"}) {
    const auto state = json.find(key);
    if (state == json.end()) return std::string("expected \"") + key + "\"";
    std::vector<float>* out = std::string(key) == "start_state" ? &pair->start_state : &pair->end_state;
    if (std::string error = ReadState(*state, key, &pair->num_blocks, &colors, out); !error.empty()) return error;
  }
  return "";
}

}  // namespace

nlohmann::json GoalToJson(const Goal& goal) {
  nlohmann::json json = {{"kind", GoalKindName(goal.kind)}, {"subject", ColorName(goal.subject)}};
  if (goal.kind == GoalKind::kRelation) json["relation"] = RelationName(goal.relation);
  if (goal.kind == GoalKind::kRegion) {
    json["region"] = RegionName(goal.region);
  } else {
    json["reference"] = ColorName(goal.reference);
  }
  return json;
}

std::string GoalFromJson(const nlohmann::json& json, Goal* goal) {
  if (!json.is_object()) return "expected an object";
  auto text = [&](const char* key) -> std::string {
    const auto it = json.find(key);
    return it != json.end() && it->is_string() ? it->get<std::string>() : "";
  };
  const std::string kind = text("kind");
  Color subject, reference = Color::kRed;
  if (!ColorFromName(text("subject"), &subject)) return "unknown subject colour " + Quoted(text("subject"));
  if (kind == "region") {
    for (int r = 0; r < kNumRegions; ++r) {
      if (text("region") == RegionName(static_cast<Region>(r))) {
        *goal = Goal::MakeRegion(subject, static_cast<Region>(r));
        return OnlyKeys(json, {"kind", "subject", "region"}, "");
      }
    }
    return "unknown region " + Quoted(text("region"));
  }
  if (!ColorFromName(text("reference"), &reference)) return "unknown reference colour " + Quoted(text("reference"));
  if (kind == "near") {
    *goal = Goal::MakeNear(subject, reference);
    return OnlyKeys(json, {"kind", "subject", "reference"}, "");
  }
  if (kind != "relation") return "unknown kind " + Quoted(kind) + " (expected relation, region or near)";
  for (int r = 0; r < kNumRelations; ++r) {
    if (text("relation") == RelationName(static_cast<Relation>(r))) {
      *goal = Goal::MakeRelation(subject, static_cast<Relation>(r), reference);
      return OnlyKeys(json, {"kind", "subject", "relation", "reference"}, "");
    }
  }
  return "unknown relation " + Quoted(text("relation")) + " (expected left_of, right_of, in_front_of or behind)";
}

std::string EpisodeToJson(const EpisodeRecord& episode, StateForm form) {
  nlohmann::json colors = nlohmann::json::array();
  for (Color color : episode.colors) colors.push_back(ColorName(color));
  nlohmann::json scene = {{"num_blocks", episode.num_blocks}, {"colors", colors}};
  if (episode.seed) scene["seed"] = *episode.seed;
  nlohmann::json states = nlohmann::json::array();
  for (int t = 0; t <= episode.steps(); ++t) states.push_back(StateToJson(episode.state(t), episode.num_blocks, form));
  nlohmann::json json = {{"format", kEpisodeFormat},
                         {"scene", scene},
                         {"instruction", episode.instruction},
                         {"states", states},
                         {"actions", episode.actions},
                         {"success", episode.success}};
  // The oracle's list, when there is one: a labelled copy (data label) or play carries none.
  if (!episode.achieved.empty()) json["achieved"] = episode.achieved;
  if (episode.goal) json["goal"] = GoalToJson(*episode.goal);
  return json.dump();
}

std::string PairToJson(const PairRecord& pair, StateForm form) {
  nlohmann::json json = {{"format", kPairFormat},
                         {"start_state", StateToJson(pair.start_state.data(), pair.num_blocks, form)},
                         {"end_state", StateToJson(pair.end_state.data(), pair.num_blocks, form)},
                         {"instruction", pair.instruction}};
  if (pair.goal) json["goal"] = GoalToJson(*pair.goal);
  return json.dump();
}

std::string ParseRecord(std::string_view line, Record* record) {
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(line);
  } catch (const nlohmann::json::exception& e) {
    // nlohmann's message, without its "[json.exception...]" prefix.
    const std::string what = e.what();
    const size_t detail = what.find("] ");
    return "invalid JSON: " + (detail == std::string::npos ? what : what.substr(detail + 2));
  }
  if (!json.is_object()) return "expected a JSON object, got " + std::string(json.type_name());
  const auto format = json.find("format");
  if (format == json.end()) {
    return std::string("missing \"format\" (expected \"") + kEpisodeFormat + "\" or \"" + kPairFormat + "\")";
  }
  if (*format == kEpisodeFormat) {
    record->kind = Record::Kind::kEpisode;
    return ParseEpisode(json, &record->episode);
  }
  if (*format == kPairFormat) {
    record->kind = Record::Kind::kPair;
    return ParsePair(json, &record->pair);
  }
  return "unknown format " + format->dump() + " (expected \"" + kEpisodeFormat + "\" or \"" + kPairFormat + "\")";
}

RecordReader::RecordReader(std::string path, bool skip_bad)
    : path_(std::move(path)), skip_bad_(skip_bad), in_(path_) {
  if (!in_) throw DataError(path_ + ": cannot open");
}

bool RecordReader::Next(Record* record) {
  size_t length = 0;
  while (ReadLineBounded(in_, kMaxLineBytes, &text_, &length, kMaxScanBytes)) {
    ++line_;
    // A line with no end in sight (e.g. /dev/zero) stops the file, skipping or not.
    if (length == kMaxScanBytes) {
      throw DataError(path_ + ":" + std::to_string(line_) + ": a line of more than " + std::to_string(kMaxScanBytes) +
                      " bytes (expected a record of at most " + std::to_string(kMaxLineBytes) + "); the rest is not read");
    }
    if (text_.find_first_not_of(" \t\r") == std::string::npos && length == text_.size()) continue;
    const std::string error = length > text_.size()
                                  ? "a line of " + std::to_string(length) + " bytes (expected a record of at most " +
                                        std::to_string(kMaxLineBytes) + ")"
                                  : ParseRecord(text_, record);
    if (error.empty()) return true;
    const std::string message = path_ + ":" + std::to_string(line_) + ": " + error;
    if (!skip_bad_) throw DataError(message);
    ++skipped_;
    if (static_cast<int>(skipped_errors_.size()) < kMaxKeptErrors) skipped_errors_.push_back(message);
  }
  if (in_.bad()) throw DataError(path_ + ":" + std::to_string(line_) + ": read error");
  return false;
}

}  // namespace higher
