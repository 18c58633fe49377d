#include "agent/mislabelling.h"

#include <gtest/gtest.h>

#include "envs/block_world.h"
#include "envs/language.h"
#include "tests/agent/random_episodes.h"

namespace higher {
namespace {

// Random-policy block-world episodes in a replay buffer, 3 blocks.
struct RandomEpisodes {
  EnvConfig config;
  Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  InstructionTable table{tokenizer, PhrasingSplit::kTrain};
  ReplayBuffer replay{4000, BlockWorld(std::make_shared<const WorldModel>(config)).observation_size(),
                      tokenizer.max_length()};
  std::vector<int64_t> ids;

  RandomEpisodes() {
    BlockWorld world(std::make_shared<const WorldModel>(config));
    std::mt19937_64 rng(3);
    ids = AddRandomEpisodes(world, tokenizer, 60, rng, &replay);
  }
};

struct Tally {
  int relabels = 0, wrong = 0;
};

// Draws relabels (random transition starts and goal states) through the mislabelling source and
// checks each against the oracle's own label: a wrong one names a training goal whose blocks are
// in the scene, false in the goal state, of the asked kind; the reward stays the oracle's.
Tally CheckRelabels(RandomEpisodes& data, double share, LabelErrorKind kind) {
  OracleRelabel oracle(data.config, data.table, true);
  Mislabelling source(data.config, data.table, &oracle, share, kind);
  const Oracle judge(data.config);
  std::mt19937_64 rng(11);
  Tally tally;
  for (int draw = 0; draw < 6000; ++draw) {
    const EpisodeView episode = data.replay.Episode(data.ids[rng() % data.ids.size()]);
    const int from = static_cast<int>(rng() % episode.length);
    const int to = from + 1 + static_cast<int>(rng() % (episode.length - from));
    HindsightGoal goal;
    if (!source.Choose(episode, from, to, rng, &goal)) continue;
    ++tally.relabels;
    const Goal truth = GoalFromIndex(source.SaidGoalIndex(episode, goal));
    const ParseResult said = Parse(data.tokenizer.Decode(goal.tokens, goal.token_count));
    EXPECT_TRUE(said.ok);
    // The reward is the true goal's: reached at the goal state.
    EXPECT_TRUE(source.Reached(episode, goal, goal.goal_state));
    if (said.goal == truth) continue;
    ++tally.wrong;
    WorldState state;
    DecodeObservation(episode.state(goal.goal_state), 3, &state);
    EXPECT_FALSE(judge.Satisfied(said.goal, state)) << GoalKey(said.goal);
    EXPECT_TRUE(GoalBlocksPresent(said.goal, state)) << GoalKey(said.goal);
    EXPECT_EQ(SplitOf(said.goal), GoalSplit::kTrain) << GoalKey(said.goal);
    if (kind == LabelErrorKind::kWrongAttribute) {
      EXPECT_EQ(said.goal.kind, truth.kind) << GoalKey(said.goal) << " for " << GoalKey(truth);
      const int changed = (said.goal.subject != truth.subject) + (said.goal.reference != truth.reference) +
                          (said.goal.relation != truth.relation) + (said.goal.region != truth.region);
      EXPECT_EQ(changed, 1) << GoalKey(said.goal) << " for " << GoalKey(truth);
    }
  }
  EXPECT_EQ(source.errors(), tally.wrong);
  return tally;
}

TEST(Mislabelling, MakesTheAskedShareOfOracleLabelsWrongOfTheAskedKind) {
  RandomEpisodes data;
  for (const LabelErrorKind kind : {LabelErrorKind::kFalseGoal, LabelErrorKind::kWrongAttribute}) {
    for (const double share : {0.0, 0.3, 1.0}) {
      const Tally tally = CheckRelabels(data, share, kind);
      ASSERT_GT(tally.relabels, 3000);
      // Binomial: 4 standard deviations of 3000 draws at 0.3 is 0.034.
      EXPECT_NEAR(static_cast<double>(tally.wrong) / tally.relabels, share, 0.034)
          << LabelErrorKindName(kind) << " at " << share;
    }
  }
}

TEST(Mislabelling, ResumesItsCountsAndNamesABadKind) {
  RandomEpisodes data;
  OracleRelabel oracle(data.config, data.table, true);
  Mislabelling source(data.config, data.table, &oracle, 0.5, LabelErrorKind::kFalseGoal);
  std::mt19937_64 rng(5);
  HindsightGoal goal;
  for (int draw = 0; draw < 200; ++draw) {
    const EpisodeView episode = data.replay.Episode(data.ids[draw % data.ids.size()]);
    source.Choose(episode, 0, episode.length, rng, &goal);
  }
  ASSERT_GT(source.errors(), 0);
  Mislabelling restored(data.config, data.table, &oracle, 0.5, LabelErrorKind::kFalseGoal);
  restored.Deserialize(source.Serialize());
  EXPECT_EQ(restored.errors(), source.errors());
  EXPECT_DOUBLE_EQ(restored.error_share(), source.error_share());
  EXPECT_THROW(restored.Deserialize("short"), std::runtime_error);
  EXPECT_THROW(LabelErrorKindFromName("false goal"), std::invalid_argument);
}

}  // namespace
}  // namespace higher
