#include "instruction_gen/label.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "data/dataset_tools.h"
#include "data/records.h"
#include "envs/language.h"

namespace higher {
namespace {

// Expert episodes whose instruction and achieved list all say one thing the oracle made up for
// the test: a label that came from the record would be this text.
std::string EpisodesToLabel(const EnvConfig& env, int episodes) {
  const std::string generated = testing::TempDir() + "/label_test_generated.jsonl";
  GenerateOptions generate;
  generate.episodes = episodes;
  generate.policy = DataPolicy::kExpert;
  generate.seed = 3;
  AtomicFile out(generated);
  GenerateDataset(env, generate, &out, nullptr);
  out.Commit();
  const std::string path = testing::TempDir() + "/label_test_in.jsonl";
  std::ofstream written(path);
  RecordReader reader(generated, false);
  for (Record record; reader.Next(&record);) {
    EpisodeRecord& episode = record.episode;
    episode.goal.reset();
    episode.instruction = "slide the " + std::string(ColorName(episode.colors[0])) + " block to the centre";
    episode.achieved = {episode.instruction};
    written << EpisodeToJson(episode) << "\n";
  }
  return path;
}

// Each episode's instruction is the generator's: one of its best descriptions of the episode's
// last state from its first (a held-out goal said the other way round), or nothing; the
// record's own instruction and the oracle's achieved list are gone.
TEST(LabelEpisodes, EachInstructionIsTheGeneratorsNeverTheRecordsOrTheOracles) {
  const EnvConfig env;
  const OpenedGenerator generator =
      OpenGenerator(std::string(HIGHER_SOURCE_DIR) + "/models/relation_generator", env.num_blocks, TokenizerConfig{}.max_length);
  const std::string in = EpisodesToLabel(env, 60);
  const std::string out_path = testing::TempDir() + "/label_test_out.jsonl";
  AtomicFile out(out_path);
  const LabelOptions options;
  const LabelSummary summary = LabelEpisodes(generator, env, in, options, &out, nullptr);
  out.Commit();
  EXPECT_EQ(summary.episodes, 60);

  RecordReader labelled(out_path, false), original(in, false);
  Record record, before;
  int with_label = 0;
  while (labelled.Next(&record)) {
    ASSERT_TRUE(original.Next(&before));
    const EpisodeRecord& episode = record.episode;
    EXPECT_TRUE(episode.achieved.empty());
    EXPECT_EQ(episode.states, before.episode.states);
    EXPECT_EQ(episode.success, !episode.instruction.empty());
    if (episode.instruction.empty()) continue;
    ++with_label;
    EXPECT_NE(episode.instruction, before.episode.instruction);
    // Among the generator's own best descriptions of this episode.
    const int last = episode.steps();
    const Descriptions d = generator.network->Beam(episode.state(0), episode.state(last), 1, options.beam, options.beam);
    const Goal goal = Parse(episode.instruction).goal;
    bool described = false;
    for (int k = 0; k < d.per_row; ++k) {
      const ParseResult said = Parse(generator.tokenizer->Decode(d.ids(0, k), d.count(0, k)));
      described = described || (said.ok && std::exp(d.log_prob(0, k)) >= options.min_probability &&
                                (said.goal == goal || OtherWayRound(said.goal) == goal));
    }
    EXPECT_TRUE(described) << episode.instruction;
    EXPECT_EQ(SplitOf(goal), GoalSplit::kTrain) << episode.instruction;
  }
  EXPECT_EQ(with_label, summary.labelled);
  EXPECT_GT(with_label, 30);
  // The file itself names no goal object and no achieved list.
  std::ifstream lines(out_path);
  for (std::string line; std::getline(lines, line);) {
    const nlohmann::json json = nlohmann::json::parse(line);
    EXPECT_EQ(json.count("goal") + json.count("achieved"), 0u) << line.substr(0, 200);
  }
}

TEST(LabelEpisodes, AnEpisodeOfAnotherBlockCountIsNamedByLine) {
  EnvConfig two;
  two.num_blocks = 2;
  const std::string in = EpisodesToLabel(two, 2);
  const EnvConfig three;
  const OpenedGenerator generator =
      OpenGenerator(std::string(HIGHER_SOURCE_DIR) + "/models/relation_generator", three.num_blocks, TokenizerConfig{}.max_length);
  AtomicFile out(testing::TempDir() + "/label_test_refused.jsonl");
  try {
    LabelEpisodes(generator, three, in, LabelOptions{}, &out, nullptr);
    FAIL() << "an episode of 2 blocks was labelled in a 3-block config";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(in + ":1: an episode of 2 blocks; the config has 3"), std::string::npos)
        << e.what();
  }
  // A config of 2 and 3 blocks labels them: the generator describes any count.
  EnvConfig mixed;
  mixed.block_counts = {2, 3};
  AtomicFile labelled(testing::TempDir() + "/label_test_mixed.jsonl");
  EXPECT_EQ(LabelEpisodes(generator, mixed, in, LabelOptions{}, &labelled, nullptr).episodes, 2);
}

}  // namespace
}  // namespace higher
