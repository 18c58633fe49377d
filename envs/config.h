// The block world's configuration: scene, actions, oracle thresholds and task mix.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/config_fields.h"
#include "base/json_fields.h"

namespace higher {

enum class ActionMode { kDiscretePush, kContinuous };

// Defaults are the project's default task (configs/default.json repeats them).
struct EnvConfig {
  // Scene
  int num_blocks = 3;               // cubes on the table, 2..5 (each a distinct palette colour)
  // A mixed world: the counts its episodes draw from, ascending (EpisodeBlocks), with num_blocks
  // the largest; empty when every episode has num_blocks. JSON: "2-5" or "2,3,5" for num_blocks.
  std::vector<int> block_counts;
  double table_size = 0.8;          // m, side of the square table; walls stand at its edge
  double block_size = 0.05;         // m, cube edge
  double min_separation = 0.1;      // m, least distance between block centres at reset
  double timestep = 0.01;           // s, physics step (Euler)
  // Actions
  ActionMode action_mode = ActionMode::kDiscretePush;
  int max_steps = 10;               // agent steps before the episode is truncated
  double push_speed = 0.5;          // m/s, pusher speed during a push and its retreat
  int push_steps = 30;              // physics steps of one push
  int settle_steps = 10;            // physics steps of retreat while the blocks settle
  double push_gap = 0.045;          // m, pusher start distance behind the block centre
  double max_speed = 0.5;           // m/s, continuous mode: pusher speed at |action| = 1
  int control_steps = 10;           // continuous mode: physics steps per action
  // Oracle thresholds
  double relation_cos = 0.8;        // "A left of B": cos(angle of A−B to −x) above this ...
  double relation_distance = 0.12;  // ... and |A−B| below this (m)
  double near_distance = 0.1;       // "A near B": |A−B| below this (m)
  // Task mix: relative weights of the goal kinds the task sampler draws (relation, region, near)
  std::array<double, 3> task_weights = {1.0, 1.0, 1.0};
};

// Every key of the env section but task_weights (an object), with its range or choices.
const std::vector<ConfigField<EnvConfig>>& EnvConfigFields();
// Reads the "env" section of a config; unknown keys and bad values throw ConfigError.
EnvConfig EnvConfigFromJson(const nlohmann::json& env, const std::string& where = "env");
nlohmann::json EnvConfigToJson(const EnvConfig& config);
// Throws ConfigError naming the first invalid field.
void ValidateEnvConfig(const EnvConfig& config, const std::string& where = "env");

// The block counts of a config's episodes: block_counts, or num_blocks alone.
std::vector<int> BlockCounts(const EnvConfig& config);
inline bool MixedBlocks(const EnvConfig& config) { return config.block_counts.size() > 1; }
// The world of one of those counts (a mixed config's scenes of n blocks).
EnvConfig WithBlocks(EnvConfig config, int num_blocks);
// The count of the episode with scene seed `seed`: one of BlockCounts, drawn from a stream of
// its own (a hash of the seed), so the seed alone gives the scene, its count included.
int EpisodeBlocks(const std::vector<int>& counts, uint64_t seed);
// "3", "2-5" or "2,3,5" as ascending counts from 2 to 5; ConfigError naming `name` otherwise.
std::vector<int> ParseBlockCounts(const std::string& text, const std::string& name);
// Counts as a config writes them: "3", "2-5" (a run of counts) or "2,3,5".
std::string BlockCountsText(const std::vector<int>& counts);

}  // namespace higher
