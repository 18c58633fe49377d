#include "envs/config.h"

#include <cmath>

namespace higher {
namespace {

constexpr const char* kGoalKindKeys[3] = {"relation", "region", "near"};

}  // namespace

EnvConfig EnvConfigFromJson(const nlohmann::json& env, const std::string& where) {
  EnvConfig config;
  JsonFields fields(env, where);
  fields.Read("num_blocks", &config.num_blocks);
  fields.Read("table_size", &config.table_size);
  fields.Read("block_size", &config.block_size);
  fields.Read("min_separation", &config.min_separation);
  fields.Read("timestep", &config.timestep);

  std::string mode = config.action_mode == ActionMode::kContinuous ? "continuous" : "push";
  fields.Read("action_mode", &mode);
  Require(mode == "push" || mode == "continuous", fields.Name("action_mode"),
          "expected \"push\" or \"continuous\", got \"" + mode + "\"");
  config.action_mode = mode == "push" ? ActionMode::kDiscretePush : ActionMode::kContinuous;

  fields.Read("max_steps", &config.max_steps);
  fields.Read("push_speed", &config.push_speed);
  fields.Read("push_steps", &config.push_steps);
  fields.Read("settle_steps", &config.settle_steps);
  fields.Read("push_gap", &config.push_gap);
  fields.Read("max_speed", &config.max_speed);
  fields.Read("control_steps", &config.control_steps);
  fields.Read("relation_cos", &config.relation_cos);
  fields.Read("relation_distance", &config.relation_distance);
  fields.Read("near_distance", &config.near_distance);

  // The task mix is an object of weights keyed by goal kind.
  if (const nlohmann::json* mix = fields.Object("task_weights")) {
    JsonFields weights(*mix, fields.Name("task_weights"));
    for (int kind = 0; kind < 3; ++kind) weights.Read(kGoalKindKeys[kind], &config.task_weights[kind]);
    weights.RejectUnknownKeys();
  }
  fields.RejectUnknownKeys();
  ValidateEnvConfig(config, where);
  return config;
}

nlohmann::json EnvConfigToJson(const EnvConfig& config) {
  nlohmann::json weights;
  for (int kind = 0; kind < 3; ++kind) weights[kGoalKindKeys[kind]] = config.task_weights[kind];
  return {
      {"num_blocks", config.num_blocks},
      {"table_size", config.table_size},
      {"block_size", config.block_size},
      {"min_separation", config.min_separation},
      {"timestep", config.timestep},
      {"action_mode", config.action_mode == ActionMode::kContinuous ? "continuous" : "push"},
      {"max_steps", config.max_steps},
      {"push_speed", config.push_speed},
      {"push_steps", config.push_steps},
      {"settle_steps", config.settle_steps},
      {"push_gap", config.push_gap},
      {"max_speed", config.max_speed},
      {"control_steps", config.control_steps},
      {"relation_cos", config.relation_cos},
      {"relation_distance", config.relation_distance},
      {"near_distance", config.near_distance},
      {"task_weights", weights},
  };
}

void ValidateEnvConfig(const EnvConfig& c, const std::string& where) {
  auto name = [&](const char* key) { return where + "." + key; };
  auto positive = [&](double value, const char* key) {
    Require(std::isfinite(value) && value > 0, name(key),
            "expected a positive number, got " + std::to_string(value));
  };
  Require(c.num_blocks >= 2 && c.num_blocks <= 5, name("num_blocks"),
          "expected an integer from 2 to 5 (one block per palette colour), got " +
              std::to_string(c.num_blocks));
  positive(c.table_size, "table_size");
  positive(c.block_size, "block_size");
  positive(c.min_separation, "min_separation");
  positive(c.timestep, "timestep");
  positive(c.push_speed, "push_speed");
  positive(c.push_gap, "push_gap");
  positive(c.max_speed, "max_speed");
  positive(c.relation_distance, "relation_distance");
  positive(c.near_distance, "near_distance");
  // Upper bounds keep one episode or push finite in time (an evaluation cannot be stopped
  // inside an episode).
  RequireWithin(c.max_steps, 1, 10000, name("max_steps"));
  RequireWithin(c.push_steps, 1, 10000, name("push_steps"));
  RequireWithin(c.settle_steps, 0, 10000, name("settle_steps"));
  RequireWithin(c.control_steps, 1, 10000, name("control_steps"));
  Require(c.timestep <= 0.05, name("timestep"), "expected at most 0.05 s (the contacts go unstable)");
  Require(c.block_size < c.table_size / 4, name("block_size"),
          "expected less than a quarter of table_size");
  // Cubes of any yaw stay apart when their centres are a diagonal apart.
  Require(c.min_separation >= c.block_size * std::sqrt(2.0), name("min_separation"),
          "expected at least block_size * sqrt(2) so blocks never overlap at reset");
  Require(c.push_gap > c.block_size / 2, name("push_gap"),
          "expected more than block_size / 2 so the pusher starts outside the block");
  Require(std::isfinite(c.relation_cos) && c.relation_cos > -1 && c.relation_cos < 1,
          name("relation_cos"), "expected a cosine strictly between -1 and 1");
  double total_weight = 0;
  for (int kind = 0; kind < 3; ++kind) {
    Require(std::isfinite(c.task_weights[kind]) && c.task_weights[kind] >= 0,
            where + ".task_weights." + kGoalKindKeys[kind], "expected a weight >= 0");
    total_weight += c.task_weights[kind];
  }
  Require(total_weight > 0, name("task_weights"), "expected at least one positive weight");
}

}  // namespace higher
