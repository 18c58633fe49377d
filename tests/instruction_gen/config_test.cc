#include "instruction_gen/config.h"

#include <gtest/gtest.h>

#include "base/json_fields.h"
#include "tests/docs_table.h"

namespace higher {
namespace {

TEST(GeneratorConfig, DefaultConfigFileRepeatsTheBuiltInDefaults) {
  const nlohmann::json file = ReadJsonFile(std::string(HIGHER_SOURCE_DIR) + "/configs/default.json");
  EXPECT_EQ(GeneratorConfigToJson(GeneratorConfigFromJson(file.at("generator"))), GeneratorConfigToJson(GeneratorConfig{}));
}

// The field table is the one declaration of each key (tests/docs_table.h says what is checked).
TEST(GeneratorConfig, TheFieldTableAgreesWithDefaultJsonAndTheDocs) {
  ExpectFieldTableAgrees(GeneratorConfigFields(), "generator", "## generator");
}

TEST(GeneratorConfig, BadValuesNameTheKey) {
  auto error = [](const char* text) { return ConfigErrorFor([&] { GeneratorConfigFromJson(nlohmann::json::parse(text)); }); };
  EXPECT_NE(error(R"({"candidates": "best"})").find("generator.candidates: expected \"argmax\""), std::string::npos);
  EXPECT_NE(error(R"({"label_states": "some"})").find("generator.label_states"), std::string::npos);
  EXPECT_NE(error(R"({"target_accuracy": 1.5})").find("generator.target_accuracy"), std::string::npos);
  EXPECT_NE(error(R"({"min_pair": 3})").find("did you mean \"min_pairs\""), std::string::npos);
  EXPECT_NE(error(R"({"hidden": 100000000})").find("generator.hidden: expected a whole number from 1 to 4096, got 100000000"), std::string::npos);
  EXPECT_NE(error(R"({"max_pairs": 2000000000})").find("generator.max_pairs"), std::string::npos);
  EXPECT_NE(error(R"({"checker_abstain": "yes"})").find("generator.checker_abstain"), std::string::npos);
  EXPECT_EQ(error(R"({"min_pairs": 0, "candidates": "beam"})"), "");
}

}  // namespace
}  // namespace higher
