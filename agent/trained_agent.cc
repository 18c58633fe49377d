#include "agent/trained_agent.h"

#include <filesystem>
#include <map>
#include <stdexcept>
#include <vector>

#include "agent/checkpoint.h"
#include "agent/relabel.h"
#include "envs/block_world.h"
#include "base/file_util.h"

namespace higher {
namespace {

// The checkpoint a path names: the file itself, or the one a run or model directory holds.
std::string CheckpointPath(const std::string& path) {
  if (!std::filesystem::is_directory(path)) return path;
  for (const char* name : {"checkpoint.bin", "agent.bin"}) {
    const std::string file = (std::filesystem::path(path) / name).string();
    if (std::filesystem::exists(file)) return file;
  }
  throw std::runtime_error(path + ": no checkpoint.bin or agent.bin in this directory (is it a run directory?)");
}

// The meta section and the configs in it; a bad one names the checkpoint.
void ReadMeta(const std::map<std::string, std::string>& sections, TrainedAgent* agent) {
  try {
    agent->meta = nlohmann::json::parse(RequireSection(sections, "meta", agent->path));
    const nlohmann::json& config = agent->meta.at("config");
    agent->env = EnvConfigFromJson(config.at("env"));
    agent->agent = AgentConfigFromJson(config.at("agent"));
    agent->tokenizer_config = TokenizerConfigFromJson(config.at("tokenizer"));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(agent->path + ": bad meta section: " + e.what());
  }
}

// A world of num_blocks blocks is one this agent can act in: a valid count, and a network
// that does not fix it.
void CheckBlocksFor(const TrainedAgent& agent, int num_blocks) {
  EnvConfig resized = agent.env;
  resized.num_blocks = num_blocks;
  ValidateEnvConfig(resized);  // the count's range, as a config's (env.num_blocks)
  if (agent.agent.state_net != "blocks") {
    throw std::runtime_error(agent.path + ": agent.state_net \"" + agent.agent.state_net +
                             "\" reads the whole observation in its first layer, so it acts only with the " +
                             std::to_string(agent.env.num_blocks) +
                             " blocks it was trained with (the \"blocks\" network takes any count)");
  }
}

// An untrained learner for this agent's configs in a world of num_blocks blocks.
std::unique_ptr<Learner> MakeLearner(const TrainedAgent& agent, int num_blocks) {
  return std::make_unique<Learner>(agent.agent, ObservationSize(num_blocks), num_blocks * kNumDirections,
                                   agent.tokenizer->vocab_size(), agent.tokenizer->max_length(), 0,
                                   ColourTokenIds(*agent.tokenizer));
}

}  // namespace

int TrainedAgent::Act(const float* observation, const std::string& instruction) const {
  std::vector<int32_t> tokens(tokenizer->max_length());
  const int32_t length = tokenizer->EncodePadded(instruction, tokens.data());
  int action = 0;
  learner->GreedyActions(observation, tokens.data(), &length, 1, tokenizer->max_length(), &action);
  return action;
}

TrainedAgent LoadTrainedAgent(const std::string& path, int num_blocks) {
  TrainedAgent agent;
  agent.path = CheckpointPath(path);
  const auto sections = ReadCheckpoint(agent.path);
  ReadMeta(sections, &agent);
  const int trained_blocks = agent.trained_blocks = agent.env.num_blocks;
  agent.trained_counts = BlockCountsText(BlockCounts(agent.env));
  agent.env = WithBlocks(agent.env, trained_blocks);  // a mixed agent acts in one count at a time
  if (num_blocks > 0 && num_blocks != trained_blocks) CheckBlocksFor(agent, num_blocks);

  // The tokenizer and the network as trained, shaped by the configs.
  agent.tokenizer = std::make_unique<Tokenizer>(
      Tokenizer::FromBytes(RequireSection(sections, "tokenizer", agent.path), agent.tokenizer_config.max_length));
  agent.learner = MakeLearner(agent, trained_blocks);
  try {
    agent.learner->Deserialize(RequireSection(sections, "learner", agent.path));
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(agent.path + ": " + e.what());
  }
  if (num_blocks <= 0 || num_blocks == trained_blocks) return agent;

  // The same weights on num_blocks slots: only the observation's size and the pushes change.
  std::unique_ptr<Learner> resized = MakeLearner(agent, num_blocks);
  resized->CopyOnlineFrom(*agent.learner);
  agent.learner = std::move(resized);
  agent.env = WithBlocks(agent.env, num_blocks);
  return agent;
}

void ExportAgent(const std::string& run, const std::string& out) {
  // The meta's config is written out in full, every key with its value, so that a later change
  // of a default cannot change what the exported network is.
  TrainedAgent agent;
  agent.path = CheckpointPath(run);
  const auto sections = ReadCheckpoint(agent.path);
  ReadMeta(sections, &agent);
  nlohmann::json meta = agent.meta;
  meta["config"]["env"] = EnvConfigToJson(agent.env);
  meta["config"]["agent"] = AgentConfigToJson(agent.agent);
  meta["config"]["tokenizer"] = TokenizerConfigToJson(agent.tokenizer_config);
  const CheckpointSections kept = {{"meta", meta.dump()},
                                   {"tokenizer", RequireSection(sections, "tokenizer", agent.path)},
                                   {"learner", RequireSection(sections, "learner", agent.path)}};
  WriteCheckpoint(out, kept);
}

}  // namespace higher
