#include "data/dataset_tools.h"

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <sstream>

namespace higher {
namespace {

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string Generate(const std::string& name, GenerateOptions options, const EnvConfig& config = EnvConfig{}) {
  const std::string path = testing::TempDir() + "/" + name;
  AtomicFile out(path);
  GenerateDataset(config, options, &out, nullptr);
  out.Commit();
  return path;
}

// The oracle's view of a pair record's two states.
void PairStates(const PairRecord& pair, WorldState* start, WorldState* end) {
  ASSERT_EQ(DecodeObservation(pair.start_state.data(), pair.num_blocks, start), "");
  ASSERT_EQ(DecodeObservation(pair.end_state.data(), pair.num_blocks, end), "");
}

TEST(GenerateDataset, SameSeedGivesIdenticalFiles) {
  GenerateOptions options;
  options.episodes = 20;
  options.seed = 5;
  const std::string a = Read(Generate("same_a.jsonl", options));
  const std::string b = Read(Generate("same_b.jsonl", options));
  EXPECT_EQ(a, b);
  options.seed = 6;
  EXPECT_NE(Read(Generate("same_c.jsonl", options)), a);
}

TEST(GenerateDataset, EpisodesAreLabelledByTheOracle) {
  GenerateOptions options;
  options.episodes = 30;
  options.policy = DataPolicy::kExpert;
  const std::string path = Generate("expert.jsonl", options);
  const Oracle oracle{EnvConfig{}};
  RecordReader reader(path, false);
  Record record;
  int episodes = 0, successes = 0;
  while (reader.Next(&record)) {
    const EpisodeRecord& episode = record.episode;
    WorldState start, end;
    ASSERT_EQ(DecodeObservation(episode.state(0), episode.num_blocks, &start), "");
    ASSERT_EQ(DecodeObservation(episode.state(episode.steps()), episode.num_blocks, &end), "");
    EXPECT_FALSE(oracle.Satisfied(*episode.goal, start));
    EXPECT_EQ(episode.success, oracle.Satisfied(*episode.goal, end));
    EXPECT_EQ(episode.achieved.size(), oracle.Achieved(start, end).size());
    for (const std::string& text : episode.achieved) {
      const Goal goal = Parse(text).goal;
      EXPECT_TRUE(oracle.Satisfied(goal, end) && !oracle.Satisfied(goal, start)) << text;
    }
    EXPECT_EQ(SplitOf(*episode.goal), GoalSplit::kTrain);
    ++episodes;
    successes += episode.success;
  }
  EXPECT_EQ(episodes, 30);
  EXPECT_GE(successes, 25);  // the expert solves nearly all
}

// A mixed world's dataset: each episode has the count its seed draws, its states that count's
// observations, and each line reads back to the same record.
TEST(GenerateDataset, AMixedWorldsEpisodesHaveTheirOwnCountsAndRoundTrip) {
  EnvConfig mixed;
  mixed.block_counts = {2, 3, 5};
  mixed.num_blocks = 5;
  GenerateOptions options;
  options.episodes = 30;
  options.policy = DataPolicy::kExpert;
  const std::string path = Generate("mixed.jsonl", options, mixed);
  std::istringstream lines(Read(path));
  std::map<int, int> counts;
  int successes = 0;
  for (std::string line; std::getline(lines, line);) {
    Record record;
    ASSERT_EQ(ParseRecord(line, &record), "") << line.substr(0, 80);
    const EpisodeRecord& episode = record.episode;
    EXPECT_EQ(episode.num_blocks, EpisodeBlocks(mixed.block_counts, episode.seed.value()));
    EXPECT_EQ(episode.states.size(), static_cast<size_t>(episode.steps() + 1) * ObservationSize(episode.num_blocks));
    WorldState end;
    ASSERT_EQ(DecodeObservation(episode.state(episode.steps()), episode.num_blocks, &end), "");
    EXPECT_EQ(EpisodeToJson(episode), line);
    counts[episode.num_blocks] += 1;
    successes += episode.success;
  }
  EXPECT_EQ(counts.size(), 3u);
  EXPECT_GE(successes, 25);  // the expert acts in every count
}

// Play data: every episode runs the step limit, with no instruction, goal, achieved list or success.
TEST(GenerateDataset, UnlabelledEpisodesCarryNoLabel) {
  GenerateOptions options;
  options.episodes = 20;
  options.unlabelled = true;
  const std::string path = Generate("unlabelled.jsonl", options);
  RecordReader reader(path, false);
  int episodes = 0;
  for (Record record; reader.Next(&record); ++episodes) {
    EXPECT_EQ(record.episode.instruction, "");
    EXPECT_FALSE(record.episode.goal.has_value());
    EXPECT_TRUE(record.episode.achieved.empty());
    EXPECT_FALSE(record.episode.success);
    EXPECT_EQ(record.episode.steps(), EnvConfig{}.max_steps);
  }
  EXPECT_EQ(episodes, 20);
  EXPECT_EQ(Read(path).find("achieved"), std::string::npos);
}

TEST(GenerateDataset, PairsDescribeWhatWasAchieved) {
  GenerateOptions options;
  options.episodes = 40;
  options.pairs = true;
  options.split = GoalSplit::kHeldout;
  options.phrasing = PhrasingSplit::kHeldout;
  const std::string path = Generate("pairs.jsonl", options);
  const Oracle oracle{EnvConfig{}};
  RecordReader reader(path, false);
  Record record;
  int pairs = 0;
  while (reader.Next(&record)) {
    ASSERT_EQ(record.kind, Record::Kind::kPair);
    WorldState start, end;
    PairStates(record.pair, &start, &end);
    EXPECT_TRUE(oracle.Satisfied(*record.pair.goal, end));
    EXPECT_FALSE(oracle.Satisfied(*record.pair.goal, start));
    ++pairs;
  }
  EXPECT_GT(pairs, 20);  // most random episodes achieve something (every block is in a region)
  EXPECT_LE(pairs, 40);
}

TEST(GenerateDataset, PairsNameThePreferredKindWheneverOneWasAchieved) {
  GenerateOptions options;
  options.episodes = 60;
  options.pairs = true;
  options.prefer = {GoalKind::kRelation};
  const std::string path = Generate("preferred_pairs.jsonl", options);
  const Oracle oracle{EnvConfig{}};
  RecordReader reader(path, false);
  Record record;
  int relation_pairs = 0;
  while (reader.Next(&record)) {
    WorldState start, end;
    PairStates(record.pair, &start, &end);
    bool relation_achieved = false;
    for (const Goal& goal : oracle.Achieved(start, end)) relation_achieved |= goal.kind == GoalKind::kRelation;
    EXPECT_EQ(record.pair.goal->kind == GoalKind::kRelation, relation_achieved) << record.pair.instruction;
    EXPECT_TRUE(oracle.Satisfied(*record.pair.goal, end));
    relation_pairs += relation_achieved ? 1 : 0;
  }
  EXPECT_GT(relation_pairs, 3);  // about one random episode in five makes a relation
}

// Span pairs: from a state of the episode to a later one; each names a goal achieved over the
// span, or is empty exactly when nothing was.
TEST(GenerateDataset, SpanPairsNameWhatTheSpanAchievedOrNothing) {
  GenerateOptions options;
  options.episodes = 80;
  options.pairs = true;
  options.spans = true;
  const std::string path = Generate("span_pairs.jsonl", options);
  const Oracle oracle{EnvConfig{}};
  RecordReader reader(path, false);
  Record record;
  int pairs = 0, nothing = 0;
  while (reader.Next(&record)) {
    WorldState start, end;
    PairStates(record.pair, &start, &end);
    const bool achieved = !oracle.Achieved(start, end).empty();
    ++pairs;
    if (record.pair.instruction.empty()) {
      EXPECT_FALSE(achieved);
      EXPECT_FALSE(record.pair.goal.has_value());
      ++nothing;
      continue;
    }
    ASSERT_TRUE(record.pair.goal.has_value());
    EXPECT_TRUE(oracle.Satisfied(*record.pair.goal, end));
    EXPECT_FALSE(oracle.Satisfied(*record.pair.goal, start));
  }
  EXPECT_EQ(pairs, 80) << "one record per episode";
  EXPECT_GT(nothing, 5);
  EXPECT_LT(nothing, 60);
  const DatasetStats stats = CheckDataset(path, false);
  EXPECT_EQ(stats.nothing_pairs, nothing);
}

TEST(CheckDataset, CountsWhatTheFileHolds) {
  GenerateOptions options;
  options.episodes = 25;
  options.form = StateForm::kNamed;
  const std::string path = Generate("check.jsonl", options);
  const DatasetStats stats = CheckDataset(path, false);
  EXPECT_EQ(stats.records, 25);
  EXPECT_EQ(stats.episodes, 25);
  EXPECT_EQ(stats.by_kind[0] + stats.by_kind[1] + stats.by_kind[2], 25);
  int64_t lengths = 0;
  for (const auto& [length, count] : stats.lengths) {
    EXPECT_GE(length, 1);
    EXPECT_LE(length, 10);
    lengths += count;
  }
  EXPECT_EQ(lengths, 25);
  const nlohmann::json json = stats.ToJson();
  EXPECT_GT(json["vocabulary_coverage"].get<double>(), 0.3);
  EXPECT_EQ(json["records"], 25);
}

}  // namespace
}  // namespace higher
