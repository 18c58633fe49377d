#include "envs/config.h"

#include <gtest/gtest.h>

#include <fstream>
#include <map>

namespace higher {
namespace {

// The ConfigError message for an env section, or "" when it is accepted.
std::string ErrorFor(const std::string& json_text) {
  try {
    EnvConfigFromJson(nlohmann::json::parse(json_text));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(EnvConfig, DefaultsAreValidAndRoundTripThroughJson) {
  const EnvConfig defaults;
  EXPECT_NO_THROW(ValidateEnvConfig(defaults));
  const EnvConfig again = EnvConfigFromJson(EnvConfigToJson(defaults));
  EXPECT_EQ(EnvConfigToJson(again), EnvConfigToJson(defaults));
}

TEST(EnvConfig, ReadsValues) {
  const EnvConfig config = EnvConfigFromJson(nlohmann::json::parse(
      R"({"num_blocks": 4, "relation_cos": 0.7, "action_mode": "continuous",
          "task_weights": {"region": 0}})"));
  EXPECT_EQ(config.num_blocks, 4);
  EXPECT_DOUBLE_EQ(config.relation_cos, 0.7);
  EXPECT_EQ(config.action_mode, ActionMode::kContinuous);
  EXPECT_DOUBLE_EQ(config.task_weights[1], 0.0);
  EXPECT_DOUBLE_EQ(config.task_weights[0], 1.0);
}

// A value of the wrong type is named by its key and shown cut, even when its bytes are not UTF-8
// (the --set fuzz target found `env.task_weights={"r\xff...elation": 2}` ending in an exception
// from nlohmann's dump instead).
TEST(EnvConfig, AWrongTypeIsShownCutAndInvalidUtf8DoesNotThrow) {
  nlohmann::json json;
  json["num_blocks"] = nlohmann::json::object({{"r\xff\xff" "elation", 2}});
  try {
    EnvConfigFromJson(json, "cfg");
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), "cfg.num_blocks: expected an integer, got {\"r\\ufffd\\ufffdelation\":2}");
  }
  json["num_blocks"] = std::string(1000, 'x');
  try {
    EnvConfigFromJson(json, "cfg");
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_LT(std::string(e.what()).size(), 200u) << e.what();
  }
}

// A mixed world: num_blocks as a range or a set, drawn per episode from the scene seed.
TEST(EnvConfig, NumBlocksTakesARangeOrASetOfCounts) {
  const EnvConfig range = EnvConfigFromJson(nlohmann::json::parse(R"({"num_blocks": "2-5"})"));
  EXPECT_EQ(range.block_counts, (std::vector<int>{2, 3, 4, 5}));
  EXPECT_EQ(range.num_blocks, 5);
  EXPECT_EQ(EnvConfigToJson(range)["num_blocks"], "2-5");
  const EnvConfig set = EnvConfigFromJson(nlohmann::json::parse(R"({"num_blocks": "3,5"})"));
  EXPECT_EQ(set.block_counts, (std::vector<int>{3, 5}));
  EXPECT_EQ(EnvConfigFromJson(EnvConfigToJson(set)).block_counts, set.block_counts);
  // One count as text is a fixed world, written back as a number.
  const EnvConfig one = EnvConfigFromJson(nlohmann::json::parse(R"({"num_blocks": "4"})"));
  EXPECT_TRUE(one.block_counts.empty());
  EXPECT_EQ(EnvConfigToJson(one)["num_blocks"], 4);
  for (const char* bad : {"5-2", "1-5", "2-9", "2,2", "2,,3", "", "2-"}) {
    const std::string error = ErrorFor(std::string(R"({"num_blocks": ")") + bad + "\"}");
    EXPECT_NE(error.find("env.num_blocks: expected a block count from 2 to 5, a range like \"2-5\""), std::string::npos)
        << bad << ": " << error;
    EXPECT_NE(error.find(std::string("got \"") + bad + "\""), std::string::npos) << error;
  }
  // Every count comes up, each from its own seeds, and the same seed always gives the same one.
  std::map<int, int> drawn;
  for (uint64_t seed = 0; seed < 4000; ++seed) drawn[EpisodeBlocks(range.block_counts, seed)] += 1;
  ASSERT_EQ(drawn.size(), 4u);
  for (const auto& [count, times] : drawn) EXPECT_NEAR(times, 1000, 120) << count;
  EXPECT_EQ(EpisodeBlocks(range.block_counts, 77), EpisodeBlocks(range.block_counts, 77));
}

TEST(EnvConfig, NumBlocksOutOfRange) {
  EXPECT_NE(ErrorFor(R"({"num_blocks": 0})").find("env.num_blocks: expected a whole number from 2 to 5, got 0"),
            std::string::npos);
  EXPECT_NE(ErrorFor(R"({"num_blocks": 9})").find("env.num_blocks"), std::string::npos);
  EXPECT_EQ(ErrorFor(R"({"num_blocks": 5})"), "");
}

TEST(EnvConfig, NegativeThresholds) {
  EXPECT_NE(ErrorFor(R"({"relation_distance": -0.1})").find("env.relation_distance: expected a positive"),
            std::string::npos);
  EXPECT_NE(ErrorFor(R"({"near_distance": 0})").find("env.near_distance"), std::string::npos);
  EXPECT_NE(ErrorFor(R"({"relation_cos": 1.5})").find("env.relation_cos"), std::string::npos);
  EXPECT_NE(ErrorFor(R"({"task_weights": {"near": -1}})").find("env.task_weights.near"),
            std::string::npos);
  EXPECT_NE(ErrorFor(R"({"task_weights": {"relation": 0, "region": 0, "near": 0}})")
                .find("at least one positive weight"),
            std::string::npos);
}

// An episode stays finite in time: evaluation cannot be stopped inside one (issue #19:
// max_steps 10^8 made `train --steps 64` run until killed).
TEST(EnvConfig, EpisodeAndPushLengthsAreBounded) {
  EXPECT_NE(ErrorFor(R"({"max_steps": 100000000})").find("env.max_steps: expected a whole number from 1 to 10000"),
            std::string::npos);
  EXPECT_NE(ErrorFor(R"({"push_steps": 100000000})").find("env.push_steps"), std::string::npos);
  EXPECT_NE(ErrorFor(R"({"settle_steps": 100000000})").find("env.settle_steps"), std::string::npos);
  EXPECT_EQ(ErrorFor(R"({"max_steps": 10000})"), "");
}

TEST(EnvConfig, UnknownKeysNameTheNearestValidOne) {
  const std::string error = ErrorFor(R"({"num_block": 3})");
  EXPECT_NE(error.find("unknown key \"num_block\""), std::string::npos) << error;
  EXPECT_NE(error.find("did you mean \"num_blocks\""), std::string::npos) << error;
  EXPECT_NE(ErrorFor(R"({"task_weights": {"relations": 1}})").find("did you mean \"relation\""),
            std::string::npos);
}

TEST(EnvConfig, WrongTypes) {
  EXPECT_NE(ErrorFor(R"({"max_steps": "three"})").find("env.max_steps: expected an integer"), std::string::npos);
  EXPECT_NE(ErrorFor(R"({"num_blocks": "three"})").find("env.num_blocks: expected a block count from 2 to 5"),
            std::string::npos);
  EXPECT_NE(ErrorFor(R"({"num_blocks": 3.5})").find("expected an integer"), std::string::npos);
  EXPECT_NE(ErrorFor(R"({"table_size": true})").find("expected a number"), std::string::npos);
  EXPECT_NE(ErrorFor(R"({"action_mode": "teleport"})").find("\"push\" or \"continuous\""),
            std::string::npos);
  EXPECT_NE(ErrorFor(R"([1, 2])").find("expected a JSON object"), std::string::npos);
}

TEST(ReadJsonFile, SyntaxErrorsNameFileLineAndColumn) {
  const std::string path = testing::TempDir() + "/bad_config.json";
  std::ofstream(path) << "{\n  \"env\": {\n    \"num_blocks\": 3,,\n  }\n}\n";
  try {
    ReadJsonFile(path);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":3:"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadJsonFile(path + ".missing"), ConfigError);
}

// A number past a double's range is named with its file, line and column (issue #19: a raw
// "json.exception.out_of_range.406 number overflow").
TEST(ReadJsonFile, NumbersOutOfRangeNameFileLineAndColumn) {
  const std::string path = testing::TempDir() + "/overflow_config.json";
  std::ofstream(path) << "{\n  \"agent\": {\n    \"gamma\": 1e999\n  }\n}\n";
  try {
    ReadJsonFile(path);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":3:14: number \"1e999\" is out of range"), std::string::npos)
        << e.what();
  }
}

// A key twice in one object is refused by name, where the last value was kept silently; a file
// past 1 MiB (or endless, as /dev/zero) is refused unread (#37).
TEST(ReadJsonFile, ADuplicateKeyOrAnEndlessFileIsRefused) {
  const std::string path = testing::TempDir() + "/duplicate_config.json";
  std::ofstream(path) << "{\"agent\": {\"gamma\": 0.5, \"gamma\": 0.7}, \"env\": {\"gamma\": 1}}\n";
  try {
    ReadJsonFile(path);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": key \"gamma\" appears twice in one object"), std::string::npos) << e.what();
  }
  // The same key in two objects is no duplicate.
  std::ofstream(path) << "{\"agent\": {\"gamma\": 0.5}, \"env\": {\"gamma\": 1}}\n";
  EXPECT_NO_THROW(ReadJsonFile(path));
  try {
    ReadJsonFile("/dev/zero");
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/zero: more than 1048576 bytes"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace higher
