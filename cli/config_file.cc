#include "cli/config_file.h"

namespace higher {

ProjectConfig LoadProjectConfig(const std::string& path) {
  ProjectConfig config;
  if (path.empty()) return config;
  const nlohmann::json root = ReadJsonFile(path);
  JsonFields sections(root, path);
  if (const nlohmann::json* env = sections.Object("env")) {
    config.env = EnvConfigFromJson(*env, path + ": env");
  }
  if (const nlohmann::json* agent = sections.Object("agent")) {
    config.agent = AgentConfigFromJson(*agent, path + ": agent");
  }
  if (const nlohmann::json* tokenizer = sections.Object("tokenizer")) {
    config.tokenizer = TokenizerConfigFromJson(*tokenizer, path + ": tokenizer");
  }
  sections.RejectUnknownKeys();
  return config;
}

}  // namespace higher
