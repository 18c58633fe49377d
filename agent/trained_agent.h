// A trained agent, ready to act: a run's configs, tokenizer and Q-network, read from its
// checkpoint (a run's replay buffer, if the file has one, is not loaded). `ExportAgent` writes
// the small file a model ships as: the same format without the replay buffer.
#pragma once

#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "agent/config.h"
#include "agent/learner.h"
#include "envs/config.h"
#include "tokenizer/tokenizer.h"

namespace higher {

struct TrainedAgent {
  std::string path;  // the checkpoint file read
  EnvConfig env;        // the world it acts in (see LoadTrainedAgent's num_blocks)
  int trained_blocks = 0;  // the block count of the world it was trained in (a mixed world's largest)
  std::string trained_counts;  // the same as text: "3", or a mixed world's "2-5"
  AgentConfig agent;
  TokenizerConfig tokenizer_config;
  nlohmann::json meta;  // env_steps, episodes, seed, relabel, wall_s, ...
  std::unique_ptr<Tokenizer> tokenizer;
  std::unique_ptr<Learner> learner;

  // The greedy push for one observation and instruction.
  int Act(const float* observation, const std::string& instruction) const;
};

// `path`: a run directory (its checkpoint.bin), an exported model directory (its agent.bin) or a
// checkpoint file. Throws std::runtime_error with a one-line message naming the file.
// `num_blocks` > 0 puts the agent in a world of that many blocks (2..kMaxBlocks): the blocks
// network's weights hold for any count (one network shared by the slots, means and maxima over
// them), so the same weights run on num_blocks slots and num_blocks x 8 pushes, and `env` says
// the new count. Another count for an MLP state network, whose first layer reads the whole
// observation, is refused. An agent trained in a mixed world acts in one count: num_blocks, or
// its largest.
TrainedAgent LoadTrainedAgent(const std::string& path, int num_blocks = 0);

// Writes OUT (atomically) with the meta, tokenizer and learner sections of `run`'s checkpoint.
void ExportAgent(const std::string& run, const std::string& out);

}  // namespace higher
