#include "envs/config.h"

#include <cmath>
#include <limits>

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

EnvConfig EnvConfigFromJson(const nlohmann::json& env, const std::string& where) {
  EnvConfig config;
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
  for (int kind = 0; kind < 3; ++kind) json["task_weights"][kGoalKindKeys[kind]] = config.task_weights[kind];
  return json;
}

void ValidateEnvConfig(const EnvConfig& c, const std::string& where) {
  // Each key's own range (a config built in code has not been read through the table), then
  // the limits that depend on other keys.
  CheckFieldRanges(EnvConfigFields(), c, where);
  CheckEnvRelations(c, where);
}

}  // namespace higher
