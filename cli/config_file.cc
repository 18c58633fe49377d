#include "cli/config_file.h"

#include "base/text_util.h"

namespace higher {

ProjectConfig LoadProjectConfig(const std::string& path, const std::vector<std::string>& overrides) {
  return ProjectConfigFromJson(path.empty() ? nlohmann::json::object() : ReadJsonFile(path), path.empty() ? "config" : path,
                               overrides);
}

ProjectConfig LoadProjectConfig(const std::string& path, int blocks) {
  return LoadProjectConfig(path, blocks > 0 ? std::vector<std::string>{"env.num_blocks=" + std::to_string(blocks)}
                                            : std::vector<std::string>{});
}

ProjectConfig ProjectConfigFromJson(nlohmann::json root, const std::string& where, const std::vector<std::string>& overrides) {
  if (!root.is_object()) throw ConfigError(where + ": expected a JSON object of sections");

  // --set section.key=value, on top of the file.
  for (const std::string& item : overrides) {
    const size_t dot = item.find('.'), equals = item.find('=');
    if (dot == std::string::npos || equals == std::string::npos || dot > equals || dot == 0 || equals == dot + 1) {
      throw ConfigError("--set " + Quoted(item) + ": expected section.key=value, e.g. agent.gamma=0.8");
    }
    const std::string section = item.substr(0, dot), key = item.substr(dot + 1, equals - dot - 1);
    const std::string text = item.substr(equals + 1);
    nlohmann::json value = nlohmann::json::parse(text, nullptr, false);
    if (value.is_discarded()) value = text;
    if (root.contains(section) && !root[section].is_object()) throw ConfigError(where + ": " + section + ": expected an object");
    root[section][key] = value;
  }

  ProjectConfig config;
  JsonFields sections(root, where);
  if (const nlohmann::json* env = sections.Object("env")) config.env = EnvConfigFromJson(*env, where + ": env");
  if (const nlohmann::json* agent = sections.Object("agent")) {
    config.agent = AgentConfigFromJson(*agent, where + ": agent");
  }
  if (const nlohmann::json* tokenizer = sections.Object("tokenizer")) {
    config.tokenizer = TokenizerConfigFromJson(*tokenizer, where + ": tokenizer");
  }
  if (const nlohmann::json* generator = sections.Object("generator")) {
    config.generator = GeneratorConfigFromJson(*generator, where + ": generator");
  }
  sections.RejectUnknownKeys();
  return config;
}

}  // namespace higher
