#include "agent/replay.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace higher {
namespace {

constexpr int kObs = 2;
constexpr int kTokens = 4;

// Adds an episode of `length` steps whose state t is (id, t), all rewards 0 but the last.
int64_t AddEpisode(ReplayBuffer* replay, int length, bool terminated, float tag) {
  std::vector<float> states;
  for (int t = 0; t <= length; ++t) {
    states.push_back(tag);
    states.push_back(static_cast<float>(t));
  }
  std::vector<int> actions(length, 1);
  std::vector<float> rewards(length, 0.0f);
  if (terminated) rewards.back() = 1.0f;
  const int32_t tokens[kTokens] = {2, 7, 3, 0};
  return replay->Add(states.data(), length, actions.data(), rewards.data(), terminated, tokens, 3);
}

// Records every choice; the goal is reached exactly at the goal state.
class RecordingSource : public RelabelSource {
 public:
  bool Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64&,
              HindsightGoal* goal) override {
    choices.push_back({from_state, goal_state, episode.length});
    goal->tokens = tokens_;
    goal->token_count = 3;
    goal->goal_state = goal_state;
    return true;
  }
  bool Reached(const EpisodeView&, const HindsightGoal& goal, int state) override { return state == goal.goal_state; }
  struct Choice {
    int from, goal, length;
  };
  std::vector<Choice> choices;

 private:
  int32_t tokens_[kTokens] = {2, 9, 3, 0};
};

SampleOptions Options(GoalStrategy strategy, int k = 4) {
  SampleOptions options;
  options.batch_size = 256;
  options.strategy = strategy;
  options.relabel_k = k;
  options.gamma = 0.5;
  return options;
}

TEST(ReplayBuffer, FinalPicksTheLastState) {
  ReplayBuffer replay(1000, kObs, kTokens);
  for (int i = 0; i < 10; ++i) AddEpisode(&replay, 3 + i % 5, false, i);
  RecordingSource source;
  std::mt19937_64 rng(1);
  Batch batch;
  replay.Sample(Options(GoalStrategy::kFinal), &source, rng, &batch);
  ASSERT_FALSE(source.choices.empty());
  for (const auto& choice : source.choices) EXPECT_EQ(choice.goal, choice.length);
}

TEST(ReplayBuffer, FutureNeverPicksAStateBeforeTheTransition) {
  ReplayBuffer replay(1000, kObs, kTokens);
  for (int i = 0; i < 10; ++i) AddEpisode(&replay, 6, false, i);
  RecordingSource source;
  std::mt19937_64 rng(2);
  Batch batch;
  for (int round = 0; round < 10; ++round) replay.Sample(Options(GoalStrategy::kFuture), &source, rng, &batch);
  bool picked_next = false, picked_later = false;
  for (const auto& choice : source.choices) {
    EXPECT_GT(choice.goal, choice.from);  // the transition's own next state at the earliest
    EXPECT_LE(choice.goal, choice.length);
    picked_next |= choice.goal == choice.from + 1;
    picked_later |= choice.goal > choice.from + 1;
  }
  EXPECT_TRUE(picked_next);
  EXPECT_TRUE(picked_later);
}

TEST(ReplayBuffer, RelabelledShareIsKOverKPlusOne) {
  ReplayBuffer replay(1000, kObs, kTokens);
  for (int i = 0; i < 10; ++i) AddEpisode(&replay, 5, false, i);
  RecordingSource source;
  std::mt19937_64 rng(3);
  Batch batch;
  int relabelled = 0;
  for (int round = 0; round < 20; ++round) {
    replay.Sample(Options(GoalStrategy::kFuture, 4), &source, rng, &batch);
    relabelled += batch.relabelled;
  }
  EXPECT_NEAR(relabelled / (20.0 * 256), 0.8, 0.03);
  replay.Sample(Options(GoalStrategy::kFuture, 0), &source, rng, &batch);
  EXPECT_EQ(batch.relabelled, 0);
}

TEST(ReplayBuffer, RelabelledRowsCarryTheGoalAndItsReward) {
  ReplayBuffer replay(1000, kObs, kTokens);
  AddEpisode(&replay, 4, false, 0);
  RecordingSource source;
  std::mt19937_64 rng(4);
  Batch batch;
  replay.Sample(Options(GoalStrategy::kFuture, 1000000), &source, rng, &batch);
  for (int row = 0; row < batch.size; ++row) {
    EXPECT_EQ(batch.tokens[row * kTokens + 1], 9);  // the source's goal, not the episode's
    const int t = static_cast<int>(batch.observations[row * kObs + 1]);
    const int next = static_cast<int>(batch.next_observations[row * kObs + 1]);
    EXPECT_EQ(next, t + 1);
    // Reached at the goal state: reward 1 and no bootstrap; else reward 0 and gamma.
    if (batch.returns[row] > 0) {
      EXPECT_EQ(batch.discounts[row], 0.0f);
    } else {
      EXPECT_EQ(batch.discounts[row], 0.5f);
    }
  }
}

TEST(ReplayBuffer, TerminatedStopsBootstrappingTruncatedDoesNot) {
  ReplayBuffer terminated_replay(100, kObs, kTokens), truncated_replay(100, kObs, kTokens);
  AddEpisode(&terminated_replay, 1, true, 0);
  AddEpisode(&truncated_replay, 1, false, 0);
  std::mt19937_64 rng(5);
  Batch batch;
  SampleOptions options = Options(GoalStrategy::kFuture, 0);
  terminated_replay.Sample(options, nullptr, rng, &batch);
  EXPECT_EQ(batch.returns[0], 1.0f);
  EXPECT_EQ(batch.discounts[0], 0.0f);
  truncated_replay.Sample(options, nullptr, rng, &batch);
  EXPECT_EQ(batch.returns[0], 0.0f);
  EXPECT_EQ(batch.discounts[0], 0.5f);  // the last state is an episode boundary, yet bootstraps
  EXPECT_EQ(batch.tokens[1], 7);
  EXPECT_EQ(batch.lengths[0], 3);
}

TEST(ReplayBuffer, NStepReturnsStopAtTheEpisodeEnd) {
  ReplayBuffer replay(100, kObs, kTokens);
  AddEpisode(&replay, 3, true, 0);
  std::mt19937_64 rng(6);
  Batch batch;
  SampleOptions options = Options(GoalStrategy::kFuture, 0);
  options.n_step = 5;
  replay.Sample(options, nullptr, rng, &batch);
  for (int row = 0; row < batch.size; ++row) {
    const int t = static_cast<int>(batch.observations[row * kObs + 1]);
    EXPECT_EQ(batch.next_observations[row * kObs + 1], 3.0f);  // always the final state
    EXPECT_FLOAT_EQ(batch.returns[row], std::pow(0.5f, 2 - t));  // the terminal reward, discounted
    EXPECT_EQ(batch.discounts[row], 0.0f);
  }
}

TEST(ReplayBuffer, WrapAroundInvalidatesOverwrittenEpisodesWhole) {
  ReplayBuffer replay(10, kObs, kTokens);
  const int64_t first = AddEpisode(&replay, 3, false, 0);   // rows 0-3
  const int64_t second = AddEpisode(&replay, 3, false, 1);  // rows 4-7
  EXPECT_EQ(replay.transitions(), 6);
  const int64_t third = AddEpisode(&replay, 3, false, 2);   // does not fit at 8: wraps over rows 0-3
  EXPECT_FALSE(replay.Valid(first));
  EXPECT_TRUE(replay.Valid(second));
  EXPECT_TRUE(replay.Valid(third));
  EXPECT_EQ(replay.transitions(), 6);
  const int64_t fourth = AddEpisode(&replay, 2, false, 3);  // rows 4-6 overlap the second
  EXPECT_FALSE(replay.Valid(second));
  EXPECT_TRUE(replay.Valid(fourth));
  EXPECT_EQ(replay.transitions(), 5);
  // Samples come only from live episodes (tags 2 and 3).
  std::mt19937_64 rng(7);
  Batch batch;
  replay.Sample(Options(GoalStrategy::kFuture, 0), nullptr, rng, &batch);
  for (int row = 0; row < batch.size; ++row) EXPECT_GE(batch.observations[row * kObs], 2.0f);
  EXPECT_THROW(AddEpisode(&replay, 10, false, 4), std::invalid_argument);
}

TEST(ReplayBuffer, SerializeRoundTrip) {
  ReplayBuffer replay(50, kObs, kTokens);
  for (int i = 0; i < 8; ++i) AddEpisode(&replay, 4, i % 2 == 0, i);
  ReplayBuffer copy(50, kObs, kTokens);
  copy.Deserialize(replay.Serialize());
  EXPECT_EQ(copy.transitions(), replay.transitions());
  EXPECT_EQ(copy.Serialize(), replay.Serialize());
  ReplayBuffer other(60, kObs, kTokens);
  EXPECT_THROW(other.Deserialize(replay.Serialize()), std::runtime_error);
  EXPECT_THROW(copy.Deserialize(replay.Serialize().substr(0, 100)), std::runtime_error);
}

// A mixed world's buffer: rows of the largest observation, each episode's states at the start
// of its rows. Every batch holds one count (the row width it says), drawn in proportion to the
// counts' transitions, and a checkpoint keeps each episode's size.
TEST(ReplayBuffer, EpisodesOfSeveralSizesSampleInBatchesOfOneSize) {
  constexpr int kWide = 5;
  ReplayBuffer replay(400, kWide, kTokens);
  const int32_t tokens[kTokens] = {2, 7, 3, 0};
  for (int e = 0; e < 30; ++e) {
    // Sizes 3 and 5 in turn, the 5s twice as long: 2/3 of transitions are of size 5.
    const int size = e % 2 == 0 ? 3 : kWide, length = size == 3 ? 3 : 6;
    std::vector<float> states;
    for (int t = 0; t <= length; ++t) {
      for (int f = 0; f < size; ++f) states.push_back(static_cast<float>(size * 100 + f));
    }
    std::vector<int> actions(length, 0);
    std::vector<float> rewards(length, 0.0f);
    replay.Add(states.data(), length, actions.data(), rewards.data(), false, tokens, 3, size);
  }
  EXPECT_THROW(replay.Add(std::vector<float>(2 * 6).data(), 1, std::vector<int>(1).data(), std::vector<float>(1).data(),
                          false, tokens, 3, 6),
               std::invalid_argument);
  std::mt19937_64 rng(3);
  SampleOptions options = Options(GoalStrategy::kFuture, 0);
  options.batch_size = 32;
  int wide_batches = 0;
  Batch batch;
  for (int draw = 0; draw < 300; ++draw) {
    replay.Sample(options, nullptr, rng, &batch);
    ASSERT_TRUE(batch.observation_size == 3 || batch.observation_size == kWide);
    ASSERT_EQ(batch.observations.size(), static_cast<size_t>(32 * batch.observation_size));
    // Every row is an episode of the batch's size, read at that size.
    for (int row = 0; row < 32; ++row) {
      for (int f = 0; f < batch.observation_size; ++f) {
        ASSERT_EQ(batch.observations[row * batch.observation_size + f], batch.observation_size * 100 + f);
        ASSERT_EQ(batch.next_observations[row * batch.observation_size + f], batch.observation_size * 100 + f);
      }
    }
    wide_batches += batch.observation_size == kWide;
  }
  EXPECT_NEAR(wide_batches / 300.0, 2.0 / 3.0, 0.08);
  EXPECT_EQ(replay.Episode(0).observation_size, 3);
  EXPECT_EQ(replay.Episode(1).observation_size, kWide);
  EXPECT_EQ(replay.Episode(0).state(1)[0], 300);

  ReplayBuffer copy(400, kWide, kTokens);
  copy.Deserialize(replay.Serialize());
  EXPECT_EQ(copy.Serialize(), replay.Serialize());
  EXPECT_EQ(copy.Episode(0).observation_size, 3);
  EXPECT_EQ(copy.Episode(1).observation_size, kWide);
}

// A buffer of one size writes the checkpoint bytes it always wrote.
TEST(ReplayBuffer, OneSizeKeepsItsCheckpointFormat) {
  ReplayBuffer replay(50, kObs, kTokens);
  for (int i = 0; i < 4; ++i) AddEpisode(&replay, 4, false, i);
  EXPECT_EQ(replay.Serialize().substr(0, 8), "HREPLAY1");
}

}  // namespace
}  // namespace higher
