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

}  // namespace

int TrainedAgent::Act(const float* observation, const std::string& instruction) const {
  std::vector<int32_t> tokens(tokenizer->max_length());
  const int32_t length = tokenizer->EncodePadded(instruction, tokens.data());
  int action = 0;
  learner->GreedyActions(observation, tokens.data(), &length, 1, tokenizer->max_length(), &action);
  return action;
}

TrainedAgent LoadTrainedAgent(const std::string& path) {
  TrainedAgent agent;
  agent.path = CheckpointPath(path);
  const auto sections = ReadCheckpoint(agent.path);
  ReadMeta(sections, &agent);

  // The tokenizer and the network, shaped by the configs.
  agent.tokenizer = std::make_unique<Tokenizer>(
      Tokenizer::FromBytes(RequireSection(sections, "tokenizer", agent.path), agent.tokenizer_config.max_length));
  const int observation_size = ObservationSize(agent.env.num_blocks);
  const int num_actions = agent.env.num_blocks * kNumDirections;
  agent.learner = std::make_unique<Learner>(agent.agent, observation_size, num_actions, agent.tokenizer->vocab_size(),
                                            agent.tokenizer->max_length(), 0, ColourTokenIds(*agent.tokenizer));
  try {
    agent.learner->Deserialize(RequireSection(sections, "learner", agent.path));
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(agent.path + ": " + e.what());
  }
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
