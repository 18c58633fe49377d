// The project's config file: one section per module, each read by that module's reader.
#pragma once

#include <string>
#include <vector>

#include "agent/config.h"
#include "envs/config.h"
#include "base/json_fields.h"
#include "instruction_gen/config.h"
#include "tokenizer/tokenizer.h"

namespace higher {

struct ProjectConfig {
  EnvConfig env;              // section "env"
  AgentConfig agent;          // section "agent"
  TokenizerConfig tokenizer;  // section "tokenizer"
  GeneratorConfig generator;  // section "generator"
};

// Defaults when path is empty; otherwise the file, whose unknown sections and keys are errors.
// Each override "section.key=value" (value as JSON, else as a string) is applied on top and
// checked like the file's own keys.
ProjectConfig LoadProjectConfig(const std::string& path, const std::vector<std::string>& overrides = {});
// The same with a command's --blocks N on top (blocks > 0: env.num_blocks = N).
ProjectConfig LoadProjectConfig(const std::string& path, int blocks);
// The same from a JSON object of sections (e.g. a run's config.json), named `where` in errors.
ProjectConfig ProjectConfigFromJson(nlohmann::json root, const std::string& where,
                                    const std::vector<std::string>& overrides = {});

}  // namespace higher
