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
  sections.RejectUnknownKeys();
  return config;
}

}  // namespace higher
