#include "agent/config.h"

#include <gtest/gtest.h>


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

// The field table is the one declaration of each key (tests/docs_table.h says what is checked).
TEST(AgentConfig, TheFieldTableAgreesWithDefaultJsonAndTheDocs) {
  ExpectFieldTableAgrees(AgentConfigFields(), "agent", "## agent");
}

// The env and tokenizer sections are checked here too: this binary knows where the sources are.
TEST(AgentConfig, TheEnvAndTokenizerFieldTablesAgreeWithDefaultJsonAndTheDocs) {
  ExpectFieldTableAgrees(EnvConfigFields(), "env", "## env", {"task_weights"});
  ExpectFieldTableAgrees(TokenizerConfigFields(), "tokenizer", "## tokenizer");
}

TEST(AgentConfig, BadValuesNameTheKey) {
  auto error = [](const char* text) { return ConfigErrorFor([&] { AgentConfigFromJson(nlohmann::json::parse(text)); }); };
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
