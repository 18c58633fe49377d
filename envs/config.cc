#include "envs/config.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

#include "base/text_util.h"

namespace higher {
namespace {

constexpr const char* kGoalKindKeys[3] = {"relation", "region", "near"};

// Positive lengths, speeds and times: any positive number (ValidateEnvConfig adds the limits
// that depend on each other).
constexpr double kLargest = std::numeric_limits<double>::max();

std::string ActionModeText(const EnvConfig& c) { return c.action_mode == ActionMode::kContinuous ? "continuous" : "push"; }
void SetActionMode(EnvConfig* c, const std::string& text) {
  c->action_mode = text == "continuous" ? ActionMode::kContinuous : ActionMode::kDiscretePush;
}

// The limits that depend on several keys, and the task mix (each key's own range is the table's).
void CheckEnvRelations(const EnvConfig& c, const std::string& where) {
  auto name = [&](const char* key) { return where + "." + key; };
  Require(c.block_size < c.table_size / 4, name("block_size"),
          "expected less than a quarter of table_size");
  // Cubes of any yaw stay apart when their centres are a diagonal apart.
  Require(c.min_separation >= c.block_size * std::sqrt(2.0), name("min_separation"),
          "expected at least block_size * sqrt(2) so blocks never overlap at reset");
  Require(c.push_gap > c.block_size / 2, name("push_gap"),
          "expected more than block_size / 2 so the pusher starts outside the block");
  double total_weight = 0;
  for (int kind = 0; kind < 3; ++kind) {
    Require(std::isfinite(c.task_weights[kind]) && c.task_weights[kind] >= 0,
            where + ".task_weights." + kGoalKindKeys[kind], "expected a weight >= 0");
    total_weight += c.task_weights[kind];
  }
  Require(total_weight > 0, name("task_weights"), "expected at least one positive weight");
}

}  // namespace

const std::vector<ConfigField<EnvConfig>>& EnvConfigFields() {
  using C = EnvConfig;
  // Upper bounds on the step counts keep one episode or push finite in time (an evaluation
  // cannot be stopped inside an episode).
  static const std::vector<ConfigField<C>> fields = {
      IntKey("num_blocks", &C::num_blocks, 2, 5),  // one block per palette colour
      NumberKey("table_size", &C::table_size, 0.0, kLargest, Ends::kLowOpen),
      NumberKey("block_size", &C::block_size, 0.0, kLargest, Ends::kLowOpen),
      NumberKey("min_separation", &C::min_separation, 0.0, kLargest, Ends::kLowOpen),
      NumberKey("timestep", &C::timestep, 0.0, 0.05, Ends::kLowOpen),  // above 0.05 s the contacts go unstable
      EnumKey<C>("action_mode", ActionModeText, SetActionMode, {"push", "continuous"}),
      IntKey("max_steps", &C::max_steps, 1, 10000),
      NumberKey("push_speed", &C::push_speed, 0.0, kLargest, Ends::kLowOpen),
      IntKey("push_steps", &C::push_steps, 1, 10000),
      IntKey("settle_steps", &C::settle_steps, 0, 10000),
      NumberKey("push_gap", &C::push_gap, 0.0, kLargest, Ends::kLowOpen),
      NumberKey("max_speed", &C::max_speed, 0.0, kLargest, Ends::kLowOpen),
      IntKey("control_steps", &C::control_steps, 1, 10000),
      NumberKey("relation_cos", &C::relation_cos, -1.0, 1.0, Ends::kOpen),
      NumberKey("relation_distance", &C::relation_distance, 0.0, kLargest, Ends::kLowOpen),
      NumberKey("near_distance", &C::near_distance, 0.0, kLargest, Ends::kLowOpen),
  };
  return fields;
}

EnvConfig EnvConfigFromJson(const nlohmann::json& json, const std::string& where) {
  EnvConfig config;
  // num_blocks as text ("2-5", "2,3,5") is a mixed world: the table reads its largest count.
  nlohmann::json env = json;
  if (env.is_object() && env.contains("num_blocks") && env["num_blocks"].is_string()) {
    const std::vector<int> counts = ParseBlockCounts(env["num_blocks"].get<std::string>(), where + ".num_blocks");
    if (counts.size() > 1) config.block_counts = counts;
    env["num_blocks"] = counts.back();
  }
  JsonFields fields(env, where);
  // The task mix is an object of weights keyed by goal kind, read before the table's check of
  // unknown keys.
  if (const nlohmann::json* mix = fields.Object("task_weights")) {
    JsonFields weights(*mix, fields.Name("task_weights"));
    for (int kind = 0; kind < 3; ++kind) weights.Read(kGoalKindKeys[kind], &config.task_weights[kind]);
    weights.RejectUnknownKeys();
  }
  ReadFields(EnvConfigFields(), &fields, &config);  // and each key's range
  CheckEnvRelations(config, where);
  return config;
}

nlohmann::json EnvConfigToJson(const EnvConfig& config) {
  nlohmann::json json = FieldsToJson(EnvConfigFields(), config);
  if (MixedBlocks(config)) json["num_blocks"] = BlockCountsText(config.block_counts);
  for (int kind = 0; kind < 3; ++kind) json["task_weights"][kGoalKindKeys[kind]] = config.task_weights[kind];
  return json;
}

void ValidateEnvConfig(const EnvConfig& c, const std::string& where) {
  // Each key's own range (a config built in code has not been read through the table), then
  // the limits that depend on other keys.
  CheckFieldRanges(EnvConfigFields(), c, where);
  if (!c.block_counts.empty()) {
    const std::string text = BlockCountsText(c.block_counts);
    Require(ParseBlockCounts(text, where + ".num_blocks") == c.block_counts && c.block_counts.back() == c.num_blocks,
            where + ".num_blocks", "the mixed counts " + text + " must ascend and end at num_blocks " +
                                       std::to_string(c.num_blocks));
  }
  CheckEnvRelations(c, where);
}

std::vector<int> BlockCounts(const EnvConfig& config) {
  return MixedBlocks(config) ? config.block_counts : std::vector<int>{config.num_blocks};
}

EnvConfig WithBlocks(EnvConfig config, int num_blocks) {
  config.num_blocks = num_blocks;
  config.block_counts.clear();
  return config;
}

int EpisodeBlocks(const std::vector<int>& counts, uint64_t seed) {
  if (counts.size() == 1) return counts[0];
  // SplitMix64's finaliser: the scene's own draws (from the seed itself) stay independent of it.
  uint64_t z = seed + 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  return counts[z % counts.size()];
}

std::vector<int> ParseBlockCounts(const std::string& text, const std::string& name) {
  const std::string expected = "expected a block count from 2 to 5, a range like \"2-5\" or a set like \"2,3,5\", got " +
                               Quoted(text, 32);
  auto count = [&](const std::string& part) {
    Require(part.size() == 1 && part[0] >= '2' && part[0] <= '5', name, expected);
    return part[0] - '0';
  };
  std::set<int> counts;
  const size_t dash = text.find('-');
  if (dash != std::string::npos) {
    const int low = count(text.substr(0, dash)), high = count(text.substr(dash + 1));
    Require(low < high, name, expected + " (a range goes from the smaller count to the larger)");
    for (int n = low; n <= high; ++n) counts.insert(n);
  } else {
    size_t begin = 0;
    for (;;) {
      const size_t comma = text.find(',', begin);
      const int n = count(text.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin));
      Require(counts.insert(n).second, name, expected + " (" + std::to_string(n) + " twice)");
      if (comma == std::string::npos) break;
      begin = comma + 1;
    }
  }
  return std::vector<int>(counts.begin(), counts.end());
}

std::string BlockCountsText(const std::vector<int>& counts) {
  const bool run = counts.size() > 2 && counts.back() - counts.front() + 1 == static_cast<int>(counts.size());
  if (run) return std::to_string(counts.front()) + "-" + std::to_string(counts.back());
  std::string text;
  for (const int n : counts) text += (text.empty() ? "" : ",") + std::to_string(n);
  return text;
}

}  // namespace higher
