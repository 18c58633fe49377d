#include "instruction_gen/higher_relabel.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <type_traits>

#include "agent/train.h"
#include "envs/goal.h"
#include "envs/language.h"
#include "envs/oracle.h"
#include "instruction_gen/offline.h"
#include "tests/agent/quick_train.h"

namespace higher {
namespace {

// The relabel path's type is built from a generator config, a tokenizer and a replay buffer:
// nothing in its constructor (or anywhere in its type) can hold an oracle.
static_assert(std::is_constructible_v<HigherRelabel, const GeneratorConfig&, const Tokenizer&, const ReplayBuffer&,
                                      uint64_t>);

constexpr int kBlocks = 3;

const Tokenizer& GrammarTokenizer() {
  static const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  return tokenizer;
}

GeneratorConfig SmallSchedule() {
  GeneratorConfig c;
  c.min_pairs = 3;
  c.retrain_every = 2;
  c.max_round_steps = 50;
  c.round_steps_per_work = 0;  // whole rounds when due (sliced rounds have their own test)
  c.label_states = "final";
  c.require_parse = false;  // a barely trained generator writes text the grammar may not parse
  // The paper's labelling (failures, from the episode's start), so that a success is one pair;
  // the tests of the other settings say so.
  c.describe_from = "episode_start";
  c.label_successes = false;
  return c;
}

// Stores an episode of 3 steps whose blocks drift by `tag`; instruction given as text.
// Successes were told `text` (by default "push the red block left of the blue block"), failures
// something else.
// `blocks`: the episode's block count (its scene's colours the first ones).
int64_t Store(ReplayBuffer* replay, HigherRelabel* source, bool success, float tag,
              const std::string& success_text = "push the red block left of the blue block", bool publish = true,
              int blocks = kBlocks) {
  const std::string text = success ? success_text : "push the green block to the front";
  const int obs = ObservationSize(blocks);
  std::vector<float> states;
  for (int t = 0; t <= 3; ++t) {
    for (int b = 0; b < blocks; ++b) {
      states.push_back(0.1f * b + tag * t);
      states.push_back(-0.1f * b);
      for (int c = 0; c < kNumColors; ++c) states.push_back(c == b ? 1.0f : 0.0f);
    }
    states.push_back(0.0f);
    states.push_back(0.0f);
  }
  EXPECT_EQ(static_cast<int>(states.size()), 4 * obs);
  std::vector<int> actions(3, 0);
  std::vector<float> rewards(3, 0.0f);
  if (success) rewards.back() = 1;
  std::vector<int32_t> tokens(GrammarTokenizer().max_length());
  const int count = GrammarTokenizer().EncodePadded(text, tokens.data());
  const int64_t id = replay->Add(states.data(), 3, actions.data(), rewards.data(), success, tokens.data(), count, obs);
  source->OnEpisodeStored(replay->Episode(id));
  if (publish) source->Publish();
  return id;
}

TEST(HigherRelabel, RelabelsOnlyFromMinPairsSuccessesOn) {
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  HigherRelabel source(SmallSchedule(), GrammarTokenizer(), replay, 0);
  std::mt19937_64 rng(0);
  HindsightGoal goal;
  const int64_t early_failure = Store(&replay, &source, false, 0.01f);
  for (int i = 0; i < 2; ++i) {
    Store(&replay, &source, true, 0.02f * (i + 1));
    EXPECT_FALSE(source.active()) << "after " << i + 1 << " pairs";
    EXPECT_FALSE(source.Choose(replay.Episode(early_failure), 0, 3, rng, &goal));
  }
  const int64_t success = Store(&replay, &source, true, 0.05f);
  EXPECT_TRUE(source.active());
  EXPECT_EQ(source.pairs(), 3);
  EXPECT_EQ(source.retrains(), 1);
  // The failures stored before are described too (the backlog), and the new ones as stored.
  ASSERT_TRUE(source.Choose(replay.Episode(early_failure), 0, 2, rng, &goal));
  EXPECT_EQ(goal.goal_state, 3);  // final-state labels
  EXPECT_EQ(goal.tokens[0], kBosId);
  EXPECT_EQ(goal.tokens[goal.token_count - 1], kEosId);
  // A new failure's labels reach sampling at Publish() (the learner may be sampling while the
  // actor's thread makes them).
  const int64_t late_failure = Store(&replay, &source, false, -0.03f, "", /*publish=*/false);
  EXPECT_FALSE(source.Choose(replay.Episode(late_failure), 1, 3, rng, &goal));
  source.Publish();
  EXPECT_TRUE(source.Choose(replay.Episode(late_failure), 1, 3, rng, &goal));
  // Successes keep their own instruction.
  EXPECT_FALSE(source.Choose(replay.Episode(success), 0, 3, rng, &goal));
  // Retrains every retrain_every new pairs.
  Store(&replay, &source, true, 0.06f);
  EXPECT_EQ(source.retrains(), 1);
  Store(&replay, &source, true, 0.07f);
  EXPECT_EQ(source.retrains(), 2);
}

// With round_steps_per_work, a round runs in slices, one per Work() call (the actor's step):
// the source turns active only when its first round ends, and then describes the backlog.
TEST(HigherRelabel, SlicedRoundsEndAfterTheirStepsInWorkCalls) {
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  GeneratorConfig config = SmallSchedule();
  config.round_steps_per_work = 10;
  config.target_accuracy = 1.01;  // unreachable: every round runs its 50 steps
  HigherRelabel source(config, GrammarTokenizer(), replay, 0);
  const int64_t failure = Store(&replay, &source, false, 0.01f);
  for (int i = 0; i < 3; ++i) Store(&replay, &source, true, 0.02f * (i + 1));
  EXPECT_TRUE(source.in_round());
  EXPECT_FALSE(source.active());
  for (int work = 1; work <= 5; ++work) {
    EXPECT_FALSE(source.active()) << "before Work() call " << work;
    source.Work();
  }
  EXPECT_FALSE(source.in_round());
  EXPECT_TRUE(source.active());
  EXPECT_EQ(source.retrains(), 1);
  EXPECT_EQ(source.generator().steps(), 50);
  source.Publish();
  std::mt19937_64 rng(0);
  HindsightGoal goal;
  EXPECT_TRUE(source.Choose(replay.Episode(failure), 0, 3, rng, &goal)) << "the backlog is described";
  // A round under way survives a checkpoint.
  Store(&replay, &source, true, 0.06f);
  Store(&replay, &source, true, 0.07f);
  ASSERT_TRUE(source.in_round());
  source.Work();
  HigherRelabel restored(config, GrammarTokenizer(), replay, 1);
  restored.Deserialize(source.Serialize());
  EXPECT_TRUE(restored.in_round());
  for (int work = 0; work < 4; ++work) restored.Work();
  EXPECT_FALSE(restored.in_round());
  EXPECT_EQ(restored.retrains(), 2);
  EXPECT_EQ(restored.generator().steps(), 100);
}

TEST(HigherRelabel, WithSparseRewardTheGoalIsReachedOnlyAtTheDescribedState) {
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  GeneratorConfig config = SmallSchedule();
  config.label_states = "all";
  config.consistent_reward = false;
  HigherRelabel source(config, GrammarTokenizer(), replay, 1);
  for (int i = 0; i < 3; ++i) Store(&replay, &source, true, 0.02f * (i + 1));
  const int64_t failure = Store(&replay, &source, false, 0.01f);
  std::mt19937_64 rng(0);
  HindsightGoal goal;
  ASSERT_TRUE(source.Choose(replay.Episode(failure), 0, 2, rng, &goal));
  EXPECT_EQ(goal.goal_state, 2);
  EXPECT_FALSE(source.Reached(replay.Episode(failure), goal, 1));
  EXPECT_TRUE(source.Reached(replay.Episode(failure), goal, 2));
  EXPECT_FALSE(source.Reached(replay.Episode(failure), goal, 3));
  // Every description it wrote was issued for telemetry, with the state it describes.
  std::vector<IssuedLabel> issued;
  source.TakeIssued(&issued);
  EXPECT_FALSE(issued.empty());
  for (const IssuedLabel& label : issued) EXPECT_EQ(label.tokens.back(), kEosId);
  issued.clear();
  source.TakeIssued(&issued);
  EXPECT_TRUE(issued.empty());
}

// In a world of several counts (a buffer of 3-block rows holding 2-block episodes too), the
// generator learns from both and describes each episode in its own blocks: a 2-block episode's
// labels name its two colours only. The state of such a source goes through its bytes.
TEST(HigherRelabel, DescribesEpisodesOfSeveralCountsEachInItsOwnBlocks) {
  ReplayBuffer replay(1000, ObservationSize(3), GrammarTokenizer().max_length());
  GeneratorConfig config = SmallSchedule();
  config.require_parse = true;
  HigherRelabel source(config, GrammarTokenizer(), replay, 4, {2, 3});
  for (int i = 0; i < 3; ++i) {
    Store(&replay, &source, true, 0.02f * (i + 1), "push the red block left of the green block", true, 2);
    Store(&replay, &source, true, 0.02f * (i + 1), "push the red block left of the blue block", true, 3);
  }
  ASSERT_TRUE(source.active());
  std::vector<int64_t> two_block;
  for (int i = 0; i < 4; ++i) two_block.push_back(Store(&replay, &source, false, 0.01f * (i + 1), "", true, 2));
  std::vector<IssuedLabel> issued;
  source.TakeIssued(&issued);
  int described = 0;
  for (const IssuedLabel& label : issued) {
    if (std::find(two_block.begin(), two_block.end(), label.episode) == two_block.end()) continue;
    const ParseResult parsed = Parse(GrammarTokenizer().Decode(label.tokens.data(), static_cast<int>(label.tokens.size())));
    ASSERT_TRUE(parsed.ok);
    EXPECT_LT(static_cast<int>(parsed.goal.subject), 2);
    if (parsed.goal.kind != GoalKind::kRegion) {
      EXPECT_LT(static_cast<int>(parsed.goal.reference), 2);
    }
    ++described;
  }
  EXPECT_GT(described, 0);
  HigherRelabel restored(config, GrammarTokenizer(), replay, 77, {2, 3});
  const std::string bytes = source.Serialize();
  EXPECT_EQ(bytes.substr(0, 16), "HIGHER-RELABEL/4");
  restored.Deserialize(bytes);
  EXPECT_EQ(restored.pairs(), source.pairs());
  for (int64_t id : two_block) {
    std::mt19937_64 a(3), b(3);
    HindsightGoal from_source, from_restored;
    ASSERT_EQ(source.Choose(replay.Episode(id), 0, 3, a, &from_source),
              restored.Choose(replay.Episode(id), 0, 3, b, &from_restored));
    if (from_source.tokens == nullptr) continue;
    EXPECT_EQ(std::vector<int32_t>(from_source.tokens, from_source.tokens + from_source.token_count),
              std::vector<int32_t>(from_restored.tokens, from_restored.tokens + from_restored.token_count));
  }
  // The generator describes the restored source's new 2-block episodes as before.
  const int64_t next = Store(&replay, &restored, false, 0.05f, "", true, 2);
  EXPECT_TRUE(replay.Valid(next));
}

TEST(HigherRelabel, SerializedStateRestoresPairsNetworksAndLabels) {
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  HigherRelabel source(SmallSchedule(), GrammarTokenizer(), replay, 2);
  for (int i = 0; i < 3; ++i) Store(&replay, &source, true, 0.02f * (i + 1));
  const int64_t failure = Store(&replay, &source, false, 0.01f);
  HigherRelabel restored(SmallSchedule(), GrammarTokenizer(), replay, 77);
  restored.Deserialize(source.Serialize());
  restored.Publish();
  EXPECT_TRUE(restored.active());
  EXPECT_EQ(restored.pairs(), 3);
  EXPECT_EQ(restored.Stats(), source.Stats());
  std::mt19937_64 rng_a(5), rng_b(5);
  HindsightGoal a, b;
  ASSERT_TRUE(source.Choose(replay.Episode(failure), 0, 3, rng_a, &a));
  ASSERT_TRUE(restored.Choose(replay.Episode(failure), 0, 3, rng_b, &b));
  EXPECT_TRUE(std::equal(a.tokens, a.tokens + a.token_count, b.tokens));
  EXPECT_THROW(restored.Deserialize("HIGHER-RELABEL/1 truncated"), std::runtime_error);
  EXPECT_THROW(restored.Deserialize("something else"), std::runtime_error);
}

TEST(HigherRelabel, NeverRelabelsWithAHeldOutGoal) {
  // A generator that learnt one sentence writes it for every state; it is used when the goal is a
  // training goal and dropped when it is a held-out one.
  std::string train_text, heldout_text;
  for (const Goal& goal : AllGoals()) {
    // Region goals of the scene's red and blue blocks: a relation can also be said the other
    // way round, which may be a training goal.
    if (goal.kind != GoalKind::kRegion || (goal.subject != Color::kRed && goal.subject != Color::kBlue)) continue;
    (SplitOf(goal) == GoalSplit::kTrain ? train_text : heldout_text) = Describe(goal);
  }
  ASSERT_FALSE(train_text.empty());
  ASSERT_FALSE(heldout_text.empty());
  GeneratorConfig config = SmallSchedule();
  config.require_parse = true;
  config.target_accuracy = 1.0;
  config.max_round_steps = 400;
  config.batch_size = 8;            // three pairs: small batches memorise them as well, and faster
  config.augment_colours = false;   // one sentence to learn, not its colour permutations
  for (const std::string& text : {train_text, heldout_text}) {
    ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
    HigherRelabel source(config, GrammarTokenizer(), replay, 3);
    for (int i = 0; i < 3; ++i) Store(&replay, &source, true, 0.02f * (i + 1), text);
    ASSERT_GT(source.Stats()["generator_token_accuracy"].get<double>(), 0.99) << text;
    const int64_t failure = Store(&replay, &source, false, 0.01f);
    std::mt19937_64 rng(0);
    HindsightGoal goal;
    const bool relabelled = source.Choose(replay.Episode(failure), 0, 3, rng, &goal);
    if (text == train_text) {
      ASSERT_TRUE(relabelled);
      const ParseResult said = Parse(GrammarTokenizer().Decode(goal.tokens, goal.token_count));
      ASSERT_TRUE(said.ok);
      EXPECT_EQ(said.goal, Parse(text).goal);
      // Consistent reward: it wrote this one sentence for every state, so it holds at each of them.
      HigherRelabel every_state([&] {
        GeneratorConfig all = config;
        all.label_states = "all";
        return all;
      }(), GrammarTokenizer(), replay, 3);
      every_state.LoadGenerator(source.generator().Serialize());
      every_state.OnEpisodeStored(replay.Episode(failure));  // labelled with every state
      every_state.Publish();
      ASSERT_TRUE(every_state.Choose(replay.Episode(failure), 0, 3, rng, &goal));
      for (int state = 1; state <= 3; ++state) EXPECT_TRUE(every_state.Reached(replay.Episode(failure), goal, state));
      EXPECT_FALSE(every_state.Choose(replay.Episode(failure), 1, 3, rng, &goal)) << "it already held at the start";
    } else {
      EXPECT_FALSE(relabelled) << "relabelled with the held-out goal \"" << text << "\"";
      EXPECT_GT(source.Stats()["generator_abstained_share"].get<double>(), 0.0);
    }
  }
}

// A source whose generator learnt one training sentence from three successes told it, and so
// writes it for every state.
GeneratorConfig MemorisingConfig() {
  GeneratorConfig config = SmallSchedule();
  config.require_parse = true;
  config.target_accuracy = 1.0;
  config.max_round_steps = 400;
  config.batch_size = 8;
  config.augment_colours = false;
  config.label_states = "all";
  return config;
}
std::string RegionText(GoalSplit split) {
  for (const Goal& goal : AllGoals()) {
    if (goal.kind == GoalKind::kRegion && goal.subject == Color::kRed && SplitOf(goal) == split) return Describe(goal);
  }
  return "";
}
void TrainOn(ReplayBuffer* replay, HigherRelabel* source, const std::string& text) {
  for (int i = 0; i < 3; ++i) Store(replay, source, true, 0.02f * (i + 1), text);
  ASSERT_GT(source->Stats()["generator_token_accuracy"].get<double>(), 0.99) << text;
}

// Described from each transition's start, a goal that held since early in the episode still
// relabels later transitions (as oracle hindsight does), and its reward comes from the same
// transition's descriptions.
TEST(HigherRelabel, TransitionStartDescriptionsRelabelEveryTransitionWithWhatChangedSinceItsStart) {
  const std::string text = RegionText(GoalSplit::kTrain);
  ASSERT_FALSE(text.empty());
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  HigherRelabel from_episode(MemorisingConfig(), GrammarTokenizer(), replay, 3);
  TrainOn(&replay, &from_episode, text);
  GeneratorConfig config = MemorisingConfig();
  config.describe_from = "transition_start";
  HigherRelabel from_transition(config, GrammarTokenizer(), replay, 3);
  from_transition.Deserialize(from_episode.Serialize());
  const int64_t failure = Store(&replay, &from_episode, false, 0.01f);
  from_transition.OnEpisodeStored(replay.Episode(failure));
  from_transition.Publish();
  std::mt19937_64 rng(0);
  HindsightGoal goal;
  EXPECT_FALSE(from_episode.Choose(replay.Episode(failure), 1, 3, rng, &goal)) << "held since state 1";
  ASSERT_TRUE(from_transition.Choose(replay.Episode(failure), 1, 3, rng, &goal));
  EXPECT_EQ(Parse(GrammarTokenizer().Decode(goal.tokens, goal.token_count)).goal, Parse(text).goal);
  EXPECT_TRUE(from_transition.Reached(replay.Episode(failure), goal, 2)) << "written for (1, 2) too";
  // Every (from, state) pair of the 3-step episode was described and issued as such.
  std::vector<IssuedLabel> issued;
  from_transition.TakeIssued(&issued);
  std::set<std::pair<int, int>> pairs;
  for (const IssuedLabel& label : issued) {
    if (label.episode == failure) pairs.insert({label.from_state, label.state});
  }
  EXPECT_EQ(pairs, (std::set<std::pair<int, int>>{{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}}));
  // The checker judges from the episode's start only: the two do not combine.
  EXPECT_THROW(GeneratorConfigFromJson({{"describe_from", "transition_start"}, {"checker_reward", true}}), std::runtime_error);
  EXPECT_THROW(GeneratorConfigFromJson({{"describe_from", "transition"}}), std::runtime_error);
}

// With label_successes a success's states are described too, except with its own instruction's
// goal (in any phrasing).
TEST(HigherRelabel, LabelSuccessesDescribesSuccessfulEpisodesButNotWithTheirOwnInstruction) {
  const std::string text = RegionText(GoalSplit::kTrain);
  const std::string other = "push the red block left of the blue block";
  ASSERT_NE(text, other);
  for (bool label_successes : {false, true}) {
    SCOPED_TRACE(label_successes);
    GeneratorConfig config = MemorisingConfig();
    config.label_successes = label_successes;
    ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
    HigherRelabel source(config, GrammarTokenizer(), replay, 3);
    TrainOn(&replay, &source, text);
    const int64_t told_other = Store(&replay, &source, true, 0.01f, other);
    const int64_t told_text = Store(&replay, &source, true, 0.01f, text);
    std::mt19937_64 rng(0);
    HindsightGoal goal;
    EXPECT_EQ(source.Choose(replay.Episode(told_other), 0, 2, rng, &goal), label_successes);
    if (label_successes) {
      EXPECT_EQ(Parse(GrammarTokenizer().Decode(goal.tokens, goal.token_count)).goal, Parse(text).goal);
    }
    EXPECT_FALSE(source.Choose(replay.Episode(told_text), 0, 2, rng, &goal)) << "its own instruction";
  }
}

// redraw_goal_state: a relabel whose goal state the generator describes as "nothing achieved"
// takes a later state it did describe; without it the transition keeps its own instruction.
// The shipped relation generator describes a 3-step episode whose blocks rest until the last
// push moves the red block far to the left of the blue one.
TEST(HigherRelabel, RedrawnGoalStatesSkipWhatTheGeneratorCallsNothing) {
  const GeneratorDir dir = LoadGeneratorDir(std::string(HIGHER_SOURCE_DIR) + "/models/relation_generator");
  const Tokenizer tokenizer = Tokenizer::FromBytes(dir.tokenizer_bytes, TokenizerConfig{}.max_length);
  WorldState rest;
  rest.num_blocks = kBlocks;
  rest.colors = {Color::kRed, Color::kBlue, Color::kGreen};
  rest.positions = {Eigen::Vector2d(0.05, 0.2), Eigen::Vector2d(0.1, 0.0), Eigen::Vector2d(-0.2, -0.25)};
  rest.pusher = Eigen::Vector2d(0.3, 0.3);
  WorldState moved = rest;
  moved.positions[0] = Eigen::Vector2d(-0.15, 0.0);  // red left of blue, 25 cm away
  const int obs = ObservationSize(kBlocks);
  std::vector<float> states(4 * obs);
  for (int t = 0; t < 4; ++t) EncodeObservation(t < 3 ? rest : moved, states.data() + t * obs);
  std::vector<int> actions(3, 0);
  std::vector<float> rewards(3, 0.0f);
  std::vector<int32_t> tokens(tokenizer.max_length());
  const int count = tokenizer.EncodePadded("push the green block to the front", tokens.data());

  for (const bool redraw : {false, true}) {
    SCOPED_TRACE(redraw);
    GeneratorConfig config;
    CopyNetworkShape(dir.config, &config);
    config.redraw_goal_state = redraw;
    ReplayBuffer replay(100, obs, tokenizer.max_length());
    HigherRelabel source(config, tokenizer, replay, 0);
    source.LoadGenerator(dir.network_bytes);
    const int64_t id = replay.Add(states.data(), 3, actions.data(), rewards.data(), false, tokens.data(), count);
    source.OnEpisodeStored(replay.Episode(id));
    source.Publish();
    std::mt19937_64 rng(0);
    HindsightGoal goal;
    ASSERT_TRUE(source.Choose(replay.Episode(id), 1, 3, rng, &goal)) << "the move is described";
    // From state 1, state 2 looks the same: "nothing achieved".
    EXPECT_EQ(source.Choose(replay.Episode(id), 1, 2, rng, &goal), redraw);
    if (redraw) {
      EXPECT_EQ(goal.goal_state, 3);
      EXPECT_TRUE(Parse(tokenizer.Decode(goal.tokens, goal.token_count)).ok);
      EXPECT_FALSE(source.Reached(replay.Episode(id), goal, 2));
      EXPECT_TRUE(source.Reached(replay.Episode(id), goal, 3));
    }
  }
}

// balance_label_kinds draws a goal kind uniformly among those a state's labels have, then a label
// of it; without it, every label is as likely.
TEST(HigherRelabel, BalancedLabelKindsDrawTheKindFirst) {
  for (bool balance : {false, true}) {
    SCOPED_TRACE(balance);
    GeneratorConfig config = SmallSchedule();
    config.min_probability = 0;  // an untrained generator: its best goals are of mixed kinds
    config.num_candidates = 16;
    config.require_parse = true;
    config.balance_label_kinds = balance;
    ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
    HigherRelabel untrained(config, GrammarTokenizer(), replay, 0);
    HigherRelabel source(config, GrammarTokenizer(), replay, 0);
    source.LoadGenerator(untrained.generator().Serialize());
    const int64_t failure = Store(&replay, &source, false, 0.01f);
    std::mt19937_64 rng(0);
    HindsightGoal goal;
    constexpr int kDraws = 4000;
    std::map<int, int> by_goal;  // by goal index: a label's goal comes in several phrasings
    for (int i = 0; i < kDraws; ++i) {
      ASSERT_TRUE(source.Choose(replay.Episode(failure), 0, 3, rng, &goal));
      const std::string text = GrammarTokenizer().Decode(goal.tokens, goal.token_count);
      const ParseResult parsed = Parse(text);
      ASSERT_TRUE(parsed.ok) << text;
      by_goal[GoalIndex(parsed.goal)] += 1;
    }
    std::map<GoalKind, int> labels_of_kind, draws_of_kind;
    for (const auto& [index, draws] : by_goal) {
      const GoalKind kind = GoalFromIndex(index).kind;
      labels_of_kind[kind] += 1;
      draws_of_kind[kind] += draws;
    }
    ASSERT_GE(labels_of_kind.size(), 2u);
    ASSERT_NE(labels_of_kind.begin()->second, labels_of_kind.rbegin()->second) << "kinds with as many labels";
    for (const auto& [kind, draws] : draws_of_kind) {
      const double expected = balance ? 1.0 / labels_of_kind.size() : static_cast<double>(labels_of_kind[kind]) / by_goal.size();
      EXPECT_NEAR(static_cast<double>(draws) / kDraws, expected, 0.03) << GoalKindName(kind);
    }
  }
}

// With paraphrase a relabel says its label's goal in a training phrasing drawn each time (as
// oracle hindsight does): every training phrasing comes up, no held-out one, and the reward
// still follows the generator's label. Without it, the one text the generator wrote.
TEST(HigherRelabel, ParaphrasedRelabelsSayTheLabelsGoalInEveryTrainingPhrasing) {
  const std::string text = RegionText(GoalSplit::kTrain);
  const Goal said = Parse(text).goal;
  std::set<std::string> training_texts;
  for (const Phrasing& phrasing : AllPhrasings(GoalKind::kRegion)) {
    if (SplitOf(phrasing) == PhrasingSplit::kTrain) training_texts.insert(NormalizeText(Realize(said, phrasing)));
  }
  ASSERT_GE(training_texts.size(), 3u);
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  GeneratorConfig config = MemorisingConfig();
  config.describe_from = "transition_start";
  HigherRelabel trained(config, GrammarTokenizer(), replay, 3);
  TrainOn(&replay, &trained, text);
  for (bool paraphrase : {true, false}) {
    SCOPED_TRACE(paraphrase);
    config.paraphrase = paraphrase;
    HigherRelabel source(config, GrammarTokenizer(), replay, 3);
    source.Deserialize(trained.Serialize());
    const int64_t failure = Store(&replay, &source, false, 0.01f);
    std::mt19937_64 rng(0);
    HindsightGoal goal;
    std::set<std::string> texts;
    for (int i = 0; i < 400; ++i) {
      ASSERT_TRUE(source.Choose(replay.Episode(failure), 1, 3, rng, &goal));
      const std::string chosen = GrammarTokenizer().Decode(goal.tokens, goal.token_count);
      EXPECT_EQ(Parse(chosen).goal, said) << chosen;
      EXPECT_TRUE(source.Reached(replay.Episode(failure), goal, 2)) << "written for (1, 2) too";
      texts.insert(chosen);
    }
    if (paraphrase) {
      EXPECT_EQ(texts, training_texts);
    } else {
      EXPECT_EQ(texts.size(), 1u);
      EXPECT_EQ(training_texts.count(*texts.begin()), 1u);
    }
  }
}

// Pairs whose start states carry `tag` in block 0's x, told `text`.
PairSet TaggedPairs(int n, float tag, const std::string& text) {
  const int obs = ObservationSize(kBlocks);
  PairSet pairs(obs, GrammarTokenizer().max_length());
  std::vector<float> start(obs, 0.0f);
  start[0] = tag;
  std::vector<int32_t> ids(GrammarTokenizer().max_length());
  const int count = GrammarTokenizer().EncodePadded(text, ids.data());
  for (int i = 0; i < n; ++i) pairs.Add(start.data(), start.data(), ids.data(), count, 0);
  return pairs;
}

// A pretrained generator's own pairs go into retraining batches beside the agent's successes,
// in the configured share; those naming a held-out goal never do.
TEST(HigherRelabel, RetrainingBatchesMixTheRehearsalPairsInTheirShare) {
  std::string train_text, heldout_text;
  for (const Goal& goal : AllGoals()) {
    if (goal.kind != GoalKind::kRelation) continue;
    (SplitOf(goal) == GoalSplit::kTrain ? train_text : heldout_text) = Describe(goal);
  }
  for (double share : {0.0, 0.5, 1.0}) {
    ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
    GeneratorConfig config = SmallSchedule();
    config.rehearsal_share = share;
    config.batch_size = 400;
    HigherRelabel source(config, GrammarTokenizer(), replay, 5);
    PairSet rehearsal = TaggedPairs(20, 7.0f, train_text);
    const PairSet heldout = TaggedPairs(5, 9.0f, heldout_text);
    for (int i = 0; i < heldout.size(); ++i) rehearsal.AddRow(heldout, i);
    EXPECT_EQ(source.SetRehearsalPairs(rehearsal), 5) << "the held-out pairs are dropped";
    EXPECT_EQ(source.rehearsal_pairs(), 20);
    for (int i = 0; i < 2; ++i) Store(&replay, &source, true, 0.02f * (i + 1));
    const PairSet batch = source.RetrainingBatch();
    ASSERT_EQ(batch.size(), 400);
    int rehearsed = 0;
    for (int i = 0; i < batch.size(); ++i) {
      EXPECT_NE(batch.start(i)[0], 9.0f) << "a held-out pair in the batch";
      rehearsed += batch.start(i)[0] == 7.0f;
    }
    SCOPED_TRACE(share);
    EXPECT_NEAR(rehearsed / 400.0, share, 0.08);
  }
  // Without rehearsal pairs every row is the agent's own, whatever the share.
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  GeneratorConfig config = SmallSchedule();
  config.rehearsal_share = 1.0;
  HigherRelabel source(config, GrammarTokenizer(), replay, 5);
  for (int i = 0; i < 2; ++i) Store(&replay, &source, true, 0.02f * (i + 1));
  const PairSet batch = source.RetrainingBatch();
  EXPECT_EQ(batch.size(), config.batch_size);
}

// A pretrained generator relabels from the first episode on, whatever min_pairs says.
TEST(HigherRelabel, APretrainedGeneratorIsActiveAtOnce) {
  ReplayBuffer replay(1000, ObservationSize(kBlocks), GrammarTokenizer().max_length());
  GeneratorConfig config = SmallSchedule();
  config.min_probability = 0;  // an untrained generator spreads its probability over every goal
  HigherRelabel trained(config, GrammarTokenizer(), replay, 0);
  HigherRelabel source(config, GrammarTokenizer(), replay, 0);
  EXPECT_FALSE(source.active());
  source.LoadGenerator(trained.generator().Serialize());
  EXPECT_TRUE(source.active());
  const int64_t failure = Store(&replay, &source, false, 0.01f);
  std::mt19937_64 rng(0);
  HindsightGoal goal;
  EXPECT_TRUE(source.Choose(replay.Episode(failure), 0, 3, rng, &goal));
}

// A short `higher train --relabel higher` run: the generator learns from the run's own
// successes, relabels, and the oracle only shows up in the telemetry.
TEST(HigherRelabel, ShortTrainingRunRelabelsWithTheGeneratorAndReportsItsPrecision) {
  const std::string run = ::testing::TempDir() + "/higher_train_run";
  std::filesystem::remove_all(run);
  TrainOptions options = QuickOptions(run);
  options.agent.epsilon_steps = 2000;
  options.agent.eval_every = 2000;
  options.agent.eval_episodes = 20;
  options.steps = 4000;
  options.relabel = RelabelKind::kHigher;
  GeneratorConfig generator;
  generator.min_pairs = 20;
  generator.retrain_every = 20;
  generator.max_round_steps = 50;
  options.make_learned_source = [generator](const Tokenizer& tokenizer, const ReplayBuffer& replay, uint64_t seed) {
    return std::unique_ptr<RelabelSource>(new HigherRelabel(generator, tokenizer, replay, seed));
  };
  const nlohmann::json last = Train(options);
  EXPECT_EQ(last["relabel"], "higher");
  EXPECT_GE(last["generator_pairs"].get<int>(), 20);
  EXPECT_TRUE(last["generator_active"].get<bool>());
  EXPECT_GT(last["generator_labels"].get<int>(), 0);
  EXPECT_GE(last["generator_precision"].get<double>(), 0.0);
  EXPECT_LE(last["generator_precision"].get<double>(), 1.0);
  EXPECT_GT(last["relabel_share"].get<double>(), 0.0);
  EXPECT_GE(last["first_relabel_env_steps"].get<int>(), 500);
  EXPECT_TRUE(std::filesystem::exists(run + "/generator/generator.json"));
  // On one thread the run is the same: labels, rounds and sampling meet in the same order.
  {
    TrainOptions serial = options;
    serial.out = run + "_serial";
    std::filesystem::remove_all(serial.out);
    serial.agent.actor_thread = false;
    nlohmann::json expected = last, got = Train(serial);
    for (nlohmann::json* line : {&expected, &got}) {
      for (const char* key : {"wall_s", "time_s", "peak_rss_mb"}) line->erase(key);
    }
    EXPECT_EQ(got.dump(), expected.dump());
  }
  // It resumes exactly (issue #19): the labels as they were made, the random streams (the
  // source's and the generator's colour augmentation) and the episodes under way are in the
  // checkpoint, so stopping at 4000 and resuming to 6000 writes the metrics of a run that went
  // to 6000 at once.
  options.resume = true;
  options.steps = 6000;
  const nlohmann::json resumed = Train(options);
  EXPECT_EQ(resumed["env_steps"], 6000);
  TrainOptions straight = options;
  straight.resume = false;
  straight.out = run + "_straight";
  std::filesystem::remove_all(straight.out);
  Train(straight);
  EXPECT_EQ(MetricsWithoutWallTime(run), MetricsWithoutWallTime(straight.out));
}

}  // namespace
}  // namespace higher
