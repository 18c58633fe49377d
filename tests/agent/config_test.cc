#include "agent/config.h"

#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <regex>
#include <set>

#include "envs/config.h"
#include "base/json_fields.h"
#include "tests/docs_table.h"
#include "tokenizer/tokenizer.h"

namespace higher {
namespace {

TEST(AgentConfig, DefaultConfigFileRepeatsTheBuiltInDefaults) {
  const nlohmann::json file = ReadJsonFile(std::string(HIGHER_SOURCE_DIR) + "/configs/default.json");
  EXPECT_EQ(AgentConfigToJson(AgentConfigFromJson(file.at("agent"))), AgentConfigToJson(AgentConfig{}));
  EXPECT_EQ(EnvConfigToJson(EnvConfigFromJson(file.at("env"))), EnvConfigToJson(EnvConfig{}));
  EXPECT_EQ(TokenizerConfigToJson(TokenizerConfigFromJson(file.at("tokenizer"))), TokenizerConfigToJson(TokenizerConfig{}));
}

// A whole number as docs/config.md writes it: "1024", "50,000,000" or "10^9".
double DocsNumber(std::string text) {
  text.erase(std::remove(text.begin(), text.end(), ','), text.end());
  const size_t power = text.find('^');
  if (power == std::string::npos) return std::stod(text);
  return std::pow(std::stod(text.substr(0, power)), std::stod(text.substr(power + 1)));
}

// The field table is the one declaration of each key: configs/default.json has exactly its keys,
// and docs/config.md has a row per key with its type, its default and (for whole numbers) its
// range, and no row for a key that is not there.
TEST(AgentConfig, TheFieldTableAgreesWithDefaultJsonAndTheDocs) {
  const nlohmann::json file = ReadJsonFile(std::string(HIGHER_SOURCE_DIR) + "/configs/default.json").at("agent");
  const std::map<std::string, DocsRow> docs = DocsConfigTable(std::string(HIGHER_SOURCE_DIR) + "/docs/config.md", "## agent");
  const AgentConfig defaults;
  std::set<std::string> keys;
  for (const ConfigField<AgentConfig>& field : AgentConfigFields()) {
    SCOPED_TRACE(field.key);
    keys.insert(field.key);
    EXPECT_TRUE(file.contains(field.key)) << "configs/default.json";
    ASSERT_EQ(docs.count(field.key), 1u) << "docs/config.md has no row";
    const DocsRow& row = docs.at(field.key);
    const char* type = field.type == FieldType::kInt ? "int" : field.type == FieldType::kNumber ? "number"
                       : field.type == FieldType::kBool ? "bool" : "string";
    EXPECT_EQ(row.type, type);
    const nlohmann::json value = FieldValue(field, defaults), written = nlohmann::json::parse(row.default_text);
    if (value.is_number()) {
      EXPECT_DOUBLE_EQ(written.get<double>(), value.get<double>()) << row.default_text;
    } else {
      EXPECT_EQ(written, value);
    }
    if (field.type == FieldType::kInt) {
      std::smatch range;
      ASSERT_TRUE(std::regex_search(row.meaning, range, std::regex("([0-9][0-9,^]*)\\.\\.([0-9][0-9,^]*)"))) << row.meaning;
      EXPECT_EQ(DocsNumber(range[1]), field.low);
      EXPECT_EQ(DocsNumber(range[2]), field.high);
    }
  }
  for (const auto& [key, row] : docs) EXPECT_EQ(keys.count(key), 1u) << key << ": a docs row for no key";
  EXPECT_EQ(file.size(), keys.size());
}

TEST(AgentConfig, BadValuesNameTheKey) {
  auto error = [](const char* text) -> std::string {
    try {
      AgentConfigFromJson(nlohmann::json::parse(text));
    } catch (const ConfigError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(error(R"({"gamma": 1.5})").find("agent.gamma"), std::string::npos);
  EXPECT_NE(error(R"({"strategy": "past"})").find("agent.strategy"), std::string::npos);
  EXPECT_NE(error(R"({"batch_size": 0})").find("agent.batch_size: expected a whole number from 1 to 65536, got 0"),
            std::string::npos);
  // Sizes that would allocate the machine's memory are refused before anything is allocated
  // (issue #19: a libtorch allocator trace, std::bad_alloc).
  EXPECT_NE(error(R"({"hidden": 100000000})").find("agent.hidden: expected a whole number from 1 to 4096"),
            std::string::npos);
  EXPECT_NE(error(R"({"replay_capacity": 2000000000})").find("agent.replay_capacity: expected a whole number from 100"),
            std::string::npos);
  EXPECT_NE(error(R"({"num_envs": 100000})").find("agent.num_envs"), std::string::npos);
  EXPECT_NE(error(R"({"learning_rat": 0.1})").find("did you mean \"learning_rate\""), std::string::npos);
  EXPECT_NE(error(R"({"encoder": "lstm"})").find("agent.encoder"), std::string::npos);
  EXPECT_NE(error(R"({"state_net": "cnn"})").find("agent.state_net"), std::string::npos);
  EXPECT_EQ(error(R"({"gamma": 0.8, "strategy": "final"})"), "");
}

}  // namespace
}  // namespace higher
