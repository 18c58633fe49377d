#include "data/records.h"

#include <gtest/gtest.h>

#include <fstream>

namespace higher {
namespace {

EpisodeRecord SampleEpisode() {
  EpisodeRecord episode;
  episode.num_blocks = 2;
  episode.colors = {Color::kRed, Color::kBlue};
  episode.seed = 17;
  episode.instruction = "push the red block left of the blue block";
  episode.goal = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);
  for (int t = 0; t < 3; ++t) {
    WorldState state;
    state.num_blocks = 2;
    state.colors = {Color::kRed, Color::kBlue};
    state.positions[0] = {0.1f * t - 0.123456789f, 0.2f};
    state.positions[1] = {0.05f, -0.3f + 0.01f * t};
    state.pusher = {0.3f, 0.1f / 3};
    std::vector<float> observation(ObservationSize(2));
    EncodeObservation(state, observation.data());
    episode.states.insert(episode.states.end(), observation.begin(), observation.end());
  }
  episode.actions = {4, 12};
  episode.success = true;
  episode.achieved = {"push the red block left of the blue block"};
  return episode;
}

PairRecord SamplePair() {
  const EpisodeRecord episode = SampleEpisode();
  PairRecord pair;
  pair.num_blocks = 2;
  pair.start_state.assign(episode.state(0), episode.state(1));
  pair.end_state.assign(episode.state(2), episode.state(2) + ObservationSize(2));
  pair.instruction = "move the blue cube near the red cube";
  pair.goal = Goal::MakeNear(Color::kBlue, Color::kRed);
  return pair;
}

std::string ErrorOf(const std::string& line) {
  Record record;
  return ParseRecord(line, &record);
}

// A valid episode line with one part replaced.
std::string EpisodeWith(const std::string& key, const nlohmann::json& value) {
  nlohmann::json json = nlohmann::json::parse(EpisodeToJson(SampleEpisode()));
  json[key] = value;
  return json.dump();
}

TEST(Records, EpisodeRoundTripsInBothStateForms) {
  const EpisodeRecord episode = SampleEpisode();
  for (StateForm form : {StateForm::kVector, StateForm::kNamed}) {
    Record record;
    ASSERT_EQ(ParseRecord(EpisodeToJson(episode, form), &record), "");
    ASSERT_EQ(record.kind, Record::Kind::kEpisode);
    const EpisodeRecord& read = record.episode;
    EXPECT_EQ(read.num_blocks, 2);
    EXPECT_EQ(read.colors, episode.colors);
    EXPECT_EQ(read.seed, episode.seed);
    EXPECT_EQ(read.instruction, episode.instruction);
    EXPECT_EQ(read.goal, episode.goal);
    EXPECT_EQ(read.states, episode.states);  // floats exactly
    EXPECT_EQ(read.actions, episode.actions);
    EXPECT_EQ(read.success, episode.success);
    EXPECT_EQ(read.achieved, episode.achieved);
  }
}

TEST(Records, PairRoundTripsInBothStateForms) {
  const PairRecord pair = SamplePair();
  for (StateForm form : {StateForm::kVector, StateForm::kNamed}) {
    Record record;
    ASSERT_EQ(ParseRecord(PairToJson(pair, form), &record), "");
    ASSERT_EQ(record.kind, Record::Kind::kPair);
    EXPECT_EQ(record.pair.num_blocks, 2);
    EXPECT_EQ(record.pair.start_state, pair.start_state);
    EXPECT_EQ(record.pair.end_state, pair.end_state);
    EXPECT_EQ(record.pair.instruction, pair.instruction);
    EXPECT_EQ(record.pair.goal, pair.goal);
  }
}

// A pair with an empty instruction says nothing was achieved: it has no goal, and may not name one.
TEST(Records, APairWithAnEmptyInstructionSaysNothingWasAchieved) {
  PairRecord nothing = SamplePair();
  nothing.instruction = "";
  nothing.goal.reset();
  Record record;
  ASSERT_EQ(ParseRecord(PairToJson(nothing), &record), "");
  EXPECT_EQ(record.pair.instruction, "");
  EXPECT_FALSE(record.pair.goal.has_value());
  nlohmann::json with_goal = nlohmann::json::parse(PairToJson(SamplePair()));
  with_goal["instruction"] = "";
  EXPECT_NE(ErrorOf(with_goal.dump()).find("an empty instruction (nothing achieved) names no goal"), std::string::npos)
      << ErrorOf(with_goal.dump());
  with_goal["instruction"] = " ";
  EXPECT_NE(ErrorOf(with_goal.dump()).find("instruction:"), std::string::npos) << "only the empty text says nothing";
}

// An episode with an empty instruction is unlabelled play: no goal, no achieved list, and no
// success it could claim.
TEST(Records, AnUnlabelledEpisodeHasNoGoalAchievedListOrSuccess) {
  EpisodeRecord play = SampleEpisode();
  play.instruction = "";
  play.goal.reset();
  play.achieved.clear();
  play.success = false;
  const std::string line = EpisodeToJson(play);
  EXPECT_EQ(nlohmann::json::parse(line).count("achieved"), 0u);
  Record record;
  ASSERT_EQ(ParseRecord(line, &record), "");
  EXPECT_EQ(record.episode.instruction, "");
  EXPECT_FALSE(record.episode.goal.has_value());
  EXPECT_EQ(record.episode.states, play.states);

  nlohmann::json claimed = nlohmann::json::parse(line);
  claimed["success"] = true;
  EXPECT_NE(ErrorOf(claimed.dump()).find("an unlabelled episode (empty instruction) has nothing to succeed at"),
            std::string::npos) << ErrorOf(claimed.dump());
  nlohmann::json with_goal = nlohmann::json::parse(EpisodeToJson(SampleEpisode()));
  with_goal["instruction"] = "";
  EXPECT_NE(ErrorOf(with_goal.dump()).find("an unlabelled episode (empty instruction) names no goal"), std::string::npos)
      << ErrorOf(with_goal.dump());
}

TEST(Records, NamedStatesAreReadable) {
  const std::string line =
      R"({"format": "higher.pair/1", "instruction": "push the red block to the centre",
          "start_state": {"blocks": [{"color": "red", "x": -0.3, "y": 0}, {"color": "blue", "x": 0.2, "y": 0.1}]},
          "end_state": {"blocks": [{"color": "red", "x": 0.0, "y": 0}, {"color": "blue", "x": 0.2, "y": 0.1}],
                        "pusher": {"x": -0.1, "y": 0}}})";
  Record record;
  ASSERT_EQ(ParseRecord(line, &record), "");
  EXPECT_FLOAT_EQ(record.pair.start_state[0], -0.3f);
  EXPECT_FLOAT_EQ(record.pair.end_state[ObservationSize(2) - 2], -0.1f);
}

TEST(Records, MalformedLinesSayWhatIsWrong) {
  const std::string good = EpisodeToJson(SampleEpisode());
  EXPECT_NE(ErrorOf(good.substr(0, good.size() / 2)).find("invalid JSON"), std::string::npos);
  EXPECT_NE(ErrorOf(EpisodeWith("format", "higher.episode/9")).find("unknown format \"higher.episode/9\""),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"scene": {}})").find("missing \"format\""), std::string::npos);

  nlohmann::json short_state = nlohmann::json::parse(good);
  short_state["states"][1].erase(short_state["states"][1].size() - 1);
  EXPECT_NE(ErrorOf(short_state.dump()).find("states[1]: expected 16 numbers, got 15"), std::string::npos)
      << ErrorOf(short_state.dump());

  nlohmann::json pink = nlohmann::json::parse(good);
  pink["scene"]["colors"][1] = "pink";
  EXPECT_NE(ErrorOf(pink.dump()).find("unknown colour \"pink\""), std::string::npos);

  nlohmann::json nan = nlohmann::json::parse(good);
  nan["states"][0][3] = nullptr;  // how a NaN comes out of most JSON writers
  EXPECT_NE(ErrorOf(nan.dump()).find("states[0][3]: expected a finite number, got null"), std::string::npos);
  std::string infinite = good;
  infinite.replace(infinite.find("\"states\":[[") + 11, 0, "1e999,");
  EXPECT_FALSE(ErrorOf(infinite).empty());
  // A block a million metres away is refused (issue #19: it was accepted).
  nlohmann::json far = nlohmann::json::parse(good);
  far["states"][0][0] = 1e6;
  EXPECT_NE(ErrorOf(far.dump()).find("states[0]: block 0 is at (1e+06, "), std::string::npos) << ErrorOf(far.dump());
  EXPECT_NE(ErrorOf(far.dump()).find("off any table"), std::string::npos);

  const std::string instruction = ErrorOf(EpisodeWith("instruction", "push the red blok left of the blue block"));
  EXPECT_NE(instruction.find("instruction: word 4 \"blok\""), std::string::npos) << instruction;
  EXPECT_NE(ErrorOf(EpisodeWith("actions", {4, 99})).find("actions[1]"), std::string::npos);
  EXPECT_NE(ErrorOf(EpisodeWith("actions", {4})).find("one more than actions"), std::string::npos);
  EXPECT_NE(ErrorOf(EpisodeWith("extra", 1)).find("unknown key \"extra\""), std::string::npos);
  EXPECT_NE(ErrorOf(EpisodeWith("goal", {{"kind", "near"}, {"subject", "red"}, {"reference", "blue"}}))
                .find("disagrees"),
            std::string::npos);

  nlohmann::json wrong_colour = nlohmann::json::parse(good);
  wrong_colour["states"][2][2] = 0;  // slot 0 no longer red
  wrong_colour["states"][2][4] = 1;  // but blue
  EXPECT_FALSE(ErrorOf(wrong_colour.dump()).empty());
  EXPECT_NE(ErrorOf("[1, 2]").find("expected a JSON object"), std::string::npos);
}

class RecordReaderTest : public testing::Test {
 protected:
  std::string Write(const std::vector<std::string>& lines) {
    // One file per test: ctest runs the tests of this suite in parallel processes.
    const std::string path = testing::TempDir() + "/" +
                             testing::UnitTest::GetInstance()->current_test_info()->name() + ".jsonl";
    std::ofstream out(path);
    for (const std::string& line : lines) out << line << "\n";
    return path;
  }
};

TEST_F(RecordReaderTest, StopsAtTheFirstBadLineWithFileAndLine) {
  const std::string path = Write({EpisodeToJson(SampleEpisode()), "", PairToJson(SamplePair()), "{not json"});
  RecordReader reader(path, false);
  Record record;
  EXPECT_TRUE(reader.Next(&record));
  EXPECT_TRUE(reader.Next(&record));  // the blank line is skipped
  EXPECT_EQ(record.kind, Record::Kind::kPair);
  try {
    reader.Next(&record);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(path + ":4: invalid JSON", 0), 0u) << e.what();
  }
}

TEST_F(RecordReaderTest, SkipBadCountsAndKeepsTheErrors) {
  const std::string good = EpisodeToJson(SampleEpisode());
  const std::string path = Write({good, "{", good, R"({"format": "higher.pair/7"})", "[]", good});
  RecordReader reader(path, true);
  Record record;
  int read = 0;
  while (reader.Next(&record)) ++read;
  EXPECT_EQ(read, 3);
  EXPECT_EQ(reader.skipped(), 3);
  ASSERT_EQ(reader.skipped_errors().size(), 3u);
  EXPECT_NE(reader.skipped_errors()[0].find(":2:"), std::string::npos);
  EXPECT_NE(reader.skipped_errors()[1].find(":4: unknown format"), std::string::npos);
  EXPECT_NE(reader.skipped_errors()[2].find(":5:"), std::string::npos);
}

// A 20 MB line (#19 measured 563 MB of peak memory for a 50 MB one) is a bad line named by its
// length, and the records after it are read.
TEST_F(RecordReaderTest, AnOverlongLineIsRefusedByLengthAndTheRestIsRead) {
  const std::string good = EpisodeToJson(SampleEpisode());
  const std::string huge = "{\"format\": \"" + std::string(20u << 20, 'x') + "\"}";
  const std::string path = Write({good, huge, good});
  RecordReader reader(path, true);
  Record record;
  int read = 0;
  while (reader.Next(&record)) ++read;
  EXPECT_EQ(read, 2);
  ASSERT_EQ(reader.skipped_errors().size(), 1u);
  const std::string& error = reader.skipped_errors()[0];
  EXPECT_EQ(error, path + ":2: a line of " + std::to_string(huge.size()) + " bytes (expected a record of at most " +
                       std::to_string(RecordReader::kMaxLineBytes) + ")");
}

// A line with no end (/dev/zero) stops the reading at a bound, with or without skipping, where
// it was read forever.
TEST_F(RecordReaderTest, AnEndlessLineStopsTheFileAtABound) {
  for (const bool skip_bad : {false, true}) {
    RecordReader reader("/dev/zero", skip_bad);
    Record record;
    try {
      reader.Next(&record);
      FAIL() << "no error";
    } catch (const DataError& e) {
      EXPECT_EQ(std::string(e.what()), "/dev/zero:1: a line of more than " + std::to_string(RecordReader::kMaxScanBytes) +
                                           " bytes (expected a record of at most " +
                                           std::to_string(RecordReader::kMaxLineBytes) + "); the rest is not read");
    }
  }
}

TEST_F(RecordReaderTest, MissingFileIsAnError) {
  EXPECT_THROW(RecordReader(testing::TempDir() + "/no_such.jsonl", false), DataError);
}

}  // namespace
}  // namespace higher
