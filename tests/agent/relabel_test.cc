#include "agent/relabel.h"

#include <gtest/gtest.h>

#include <set>

#include "envs/block_world.h"
#include "envs/language.h"
#include "tests/agent/random_episodes.h"

namespace higher {
namespace {

SampleOptions Options(GoalStrategy strategy, int k) {
  SampleOptions options;
  options.batch_size = 256;
  options.strategy = strategy;
  options.relabel_k = k;
  options.gamma = 0.5;
  return options;
}

TEST(InstructionTable, HoldsEveryTrainingPhrasingOfEveryGoal) {
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  const InstructionTable table(tokenizer, PhrasingSplit::kTrain);
  const Goal goal = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);
  ASSERT_EQ(table.phrasings(goal), 96);  // of 126 in templates 0, 2 and 3: 30 are held-out combinations
  const InstructionTable combinations(tokenizer, PhrasingSplit::kHeldoutCombination);
  EXPECT_EQ(combinations.phrasings(goal), 30);
  // Relabels are said from the training table (oracle and HIGhER alike: HigherRelabel's
  // phrasings_), so no held-out combination is ever a relabel.
  std::set<std::string> held_out;
  for (int p = 0; p < combinations.phrasings(goal); ++p) {
    int count = 0;
    const int32_t* ids = combinations.Tokens(goal, p, &count);
    held_out.insert(tokenizer.Decode(ids, count));
  }
  for (int p = 0; p < table.phrasings(goal); ++p) {
    int count = 0;
    const int32_t* ids = table.Tokens(goal, p, &count);
    EXPECT_EQ(held_out.count(tokenizer.Decode(ids, count)), 0u) << tokenizer.Decode(ids, count);
  }
  for (int p = 0; p < table.phrasings(goal); ++p) {
    int count = 0;
    const int32_t* ids = table.Tokens(goal, p, &count);
    const ParseResult parsed = Parse(tokenizer.Decode(ids, count));
    ASSERT_TRUE(parsed.ok);
    EXPECT_EQ(parsed.goal, goal);
  }
}

TEST(OracleRelabel, RewardsAreTheOraclesVerdictOnTheNextState) {
  // Random block-world episodes, relabelled by the oracle.
  const EnvConfig config;
  auto model = std::make_shared<const WorldModel>(config);
  BlockWorld world(model);
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  const InstructionTable table(tokenizer, PhrasingSplit::kTrain);
  OracleRelabel source(config, table, true);
  ReplayBuffer replay(2000, world.observation_size(), tokenizer.max_length());
  std::mt19937_64 rng(8);
  AddRandomEpisodes(world, tokenizer, 20, rng, &replay);
  Batch batch;
  replay.Sample(Options(GoalStrategy::kFuture, 1000000), &source, rng, &batch);
  const Oracle oracle(config);
  int relabelled = 0, rewarded = 0;
  for (int row = 0; row < batch.size; ++row) {
    const std::string text = tokenizer.Decode(batch.tokens.data() + row * batch.token_length, batch.lengths[row]);
    const ParseResult parsed = Parse(text);
    ASSERT_TRUE(parsed.ok) << text;
    EXPECT_EQ(SplitOf(parsed.goal), GoalSplit::kTrain) << "a held-out goal was trained on: " << text;
    WorldState before, after;
    DecodeObservation(batch.observations.data() + row * batch.observation_size, 3, &before);
    DecodeObservation(batch.next_observations.data() + row * batch.observation_size, 3, &after);
    EXPECT_EQ(batch.returns[row] > 0, oracle.Satisfied(parsed.goal, after)) << text;
    EXPECT_FALSE(oracle.Satisfied(parsed.goal, before)) << text;  // achieved since the transition began
    relabelled += 1;
    rewarded += batch.returns[row] > 0;
  }
  EXPECT_GT(relabelled, 100);
  EXPECT_GT(rewarded, 10);
}

}  // namespace
}  // namespace higher

namespace higher {
namespace {

TEST(OracleRelabel, BalancingDrawsAKindFirst) {
  // One random episode's last transition, relabelled many times with and without balancing.
  const EnvConfig config;
  auto model = std::make_shared<const WorldModel>(config);
  BlockWorld world(model);
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  const InstructionTable table(tokenizer, PhrasingSplit::kTrain);
  // A start with the red block far from blue, an end with it just left of blue.
  WorldState start;
  start.num_blocks = 3;
  start.colors = {Color::kRed, Color::kBlue, Color::kGreen};
  start.positions[0] = {-0.3, -0.3};
  start.positions[1] = {0.0, 0.0};
  start.positions[2] = {0.3, 0.3};
  WorldState end = start;
  end.positions[0] = {-0.08, 0.0};
  std::vector<float> states(2 * world.observation_size());
  EncodeObservation(start, states.data());
  EncodeObservation(end, states.data() + world.observation_size());
  EpisodeView episode;
  episode.length = 1;
  episode.observation_size = world.observation_size();
  episode.states = states.data();
  auto share = [&](bool balance, GoalKind kind) {
    OracleRelabel source(config, table, balance);
    std::mt19937_64 rng(1);
    int count = 0;
    for (int i = 0; i < 3000; ++i) {
      HindsightGoal goal;
      EXPECT_TRUE(source.Choose(episode, 0, 1, rng, &goal));
      count += GoalFromIndex(static_cast<int>(goal.label)).kind == kind;
    }
    return count / 3000.0;
  };
  // Achieved: red left of blue, blue right of red (relations), red in the centre (region), red
  // near blue, blue near red; the held-out ones among them are never drawn. By kind 1/3 each.
  Goal left, right;
  left.kind = right.kind = GoalKind::kRelation;
  left.subject = right.reference = Color::kRed;
  left.reference = right.subject = Color::kBlue;
  left.relation = Relation::kLeftOf;
  right.relation = Relation::kRightOf;
  ASSERT_EQ(Parse("push the red block left of the blue block").goal, left);
  Goal near_blue = left, near_red = right;
  near_blue.kind = near_red.kind = GoalKind::kNear;
  auto training = [](const Goal& goal) { return SplitOf(goal) == GoalSplit::kTrain ? 1 : 0; };
  const int relations = training(left) + training(right);
  const double goals = relations + 1 + training(near_blue) + training(near_red);
  Goal region;
  region.kind = GoalKind::kRegion;
  region.subject = Color::kRed;
  region.region = Region::kCentre;
  ASSERT_EQ(SplitOf(region), GoalSplit::kTrain);
  EXPECT_NEAR(share(false, GoalKind::kRelation), relations / goals, 0.03);
  EXPECT_NEAR(share(false, GoalKind::kRegion), 1 / goals, 0.03);
  EXPECT_NEAR(share(true, GoalKind::kRelation), 1.0 / 3, 0.03);
  EXPECT_NEAR(share(true, GoalKind::kRegion), 1.0 / 3, 0.03);
}

}  // namespace
}  // namespace higher
