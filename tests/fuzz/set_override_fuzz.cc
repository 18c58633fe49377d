// libFuzzer harness: the project config through `--set` overrides, one per input line, as the
// command line gives them (any bytes: section, key and value as typed). Bad overrides are a
// ConfigError naming them, never a crash or another exception; a config they make writes back
// to a file that reads the same.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "cli/config_file.h"

namespace {

nlohmann::json Written(const higher::ProjectConfig& config) {
  return {{"env", higher::EnvConfigToJson(config.env)},
          {"agent", higher::AgentConfigToJson(config.agent)},
          {"tokenizer", higher::TokenizerConfigToJson(config.tokenizer)},
          {"generator", higher::GeneratorConfigToJson(config.generator)}};
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> overrides;
  for (size_t start = 0; start <= text.size();) {
    const size_t end = std::min(text.find('\n', start), text.size());
    overrides.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  higher::ProjectConfig config;
  try {
    config = higher::LoadProjectConfig("", overrides);
  } catch (const higher::ConfigError&) {
    return 0;
  }
  // Every section written out and read again as a --set of each key gives the same config.
  const nlohmann::json written = Written(config);
  std::vector<std::string> again;
  for (const auto& [section, keys] : written.items()) {
    for (const auto& [key, value] : keys.items()) again.push_back(section + "." + key + "=" + value.dump());
  }
  if (Written(higher::LoadProjectConfig("", again)) != written) std::abort();
  return 0;
}
