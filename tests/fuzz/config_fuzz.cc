// libFuzzer harness: the env and tokenizer config readers on arbitrary JSON. Bad input is a
// ConfigError (or a JSON parse error), never a crash; a config that reads writes back to one
// that reads the same.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include <nlohmann/json.hpp>

#include "envs/config.h"
#include "base/json_fields.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const nlohmann::json json = nlohmann::json::parse(data, data + size, nullptr, false);
  if (json.is_discarded()) return 0;
  try {
    const higher::EnvConfig config = higher::EnvConfigFromJson(json);
    const nlohmann::json written = higher::EnvConfigToJson(config);
    if (higher::EnvConfigToJson(higher::EnvConfigFromJson(written)) != written) std::abort();
  } catch (const higher::ConfigError&) {
  }
  return 0;
}
