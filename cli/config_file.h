// The project's config file: one JSON object with a section per module.
#pragma once

#include <string>

#include "agent/config.h"
#include "envs/config.h"
#include "tokenizer/tokenizer.h"

namespace higher {

struct ProjectConfig {
  EnvConfig env;              // section "env"
  AgentConfig agent;          // section "agent"
  TokenizerConfig tokenizer;  // section "tokenizer"
};

// Defaults when path is empty; otherwise the file, whose unknown sections and keys are errors.
ProjectConfig LoadProjectConfig(const std::string& path);

}  // namespace higher
