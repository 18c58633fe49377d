#include "instruction_gen/models.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <set>

#include "agent/relabel.h"
#include "envs/goal.h"
#include "envs/language.h"
#include "tokenizer/tokenizer.h"

namespace higher {
namespace {

constexpr int kBlocks = 2;
constexpr int kVocab = 12;
constexpr int kLength = 8;

int Obs() { return ObservationSize(kBlocks); }

// n pairs with distinct states; pair i's instruction is BOS, (4 + i % 8), (4 + (i * 3) % 8), EOS.
PairSet TinyPairs(int n) {
  PairSet pairs(Obs(), kLength);
  for (int i = 0; i < n; ++i) {
    std::vector<float> start(Obs(), 0.0f), end(Obs(), 0.0f);
    start[0] = 0.05f * i;
    end[0] = -0.05f * i;
    end[1] = 0.1f * (i % 3);
    std::vector<int32_t> ids(kLength, kPadId);
    ids[0] = kBosId;
    ids[1] = 4 + i % 8;
    ids[2] = 4 + (i * 3) % 8;
    ids[3] = kEosId;
    pairs.Add(start.data(), end.data(), ids.data(), 4, 0);
  }
  return pairs;
}

std::vector<int> AllRows(const PairSet& pairs) {
  std::vector<int> rows(pairs.size());
  for (int i = 0; i < pairs.size(); ++i) rows[i] = i;
  return rows;
}

// The generator's shapes: block codes alone without input feeding (the shipped models/default
// generator), with it, and pair codes with and without their geometry inputs. Every decoding
// and saving test runs on each.
std::vector<GeneratorConfig> BothShapes() {
  GeneratorConfig text;
  text.decoder = "text";
  GeneratorConfig blocks_only = text, blocks_fed = text, with_pairs = text, pair_offsets_only = text;
  blocks_only.input_feeding = false;
  with_pairs.pair_codes = true;
  pair_offsets_only.pair_codes = true;
  pair_offsets_only.pair_geometry = false;
  return {blocks_only, blocks_fed, with_pairs, pair_offsets_only};
}

// Whether a decoded row is BOS ... EOS within the length, padding after it, no EOS before.
void ExpectWellFormed(const Descriptions& d, int row, int k) {
  const int count = d.count(row, k);
  ASSERT_GE(count, 2);
  ASSERT_LE(count, kLength);
  const int32_t* ids = d.ids(row, k);
  EXPECT_EQ(ids[0], kBosId);
  EXPECT_EQ(ids[count - 1], kEosId);
  for (int p = 1; p < count - 1; ++p) EXPECT_NE(ids[p], kEosId) << "EOS before the end at " << p;
  for (int p = count; p < kLength; ++p) EXPECT_EQ(ids[p], kPadId);
}

TEST(InstructionGenerator, UntrainedDecodesEndWithEosWithinTheMaximumLength) {
  for (const GeneratorConfig& config : BothShapes()) {
    SCOPED_TRACE(GeneratorConfigToJson(config).dump());
    InstructionGenerator generator(config, Obs(), kVocab, kLength, 1);
    const PairSet pairs = TinyPairs(6);
    const Descriptions greedy = generator.Greedy(pairs.start(0), pairs.end(0), 6);
    const Descriptions beam = generator.Beam(pairs.start(0), pairs.end(0), 6, 3, 3);
    const Descriptions sampled = generator.Sample(pairs.start(0), pairs.end(0), 6, 2, 5);
    for (int i = 0; i < 6; ++i) {
      ExpectWellFormed(greedy, i, 0);
      for (int k = 0; k < 3; ++k) ExpectWellFormed(beam, i, k);
      for (int k = 0; k < 2; ++k) ExpectWellFormed(sampled, i, k);
      EXPECT_LE(greedy.log_prob(i, 0), 0.0f);
    }
  }
}

// Trains on the tiny pairs until every token is right (or gives up after 600 steps).
InstructionGenerator* Overfit(InstructionGenerator* generator, const PairSet& pairs) {
  for (int step = 0; step < 600 && generator->TokenAccuracy(pairs, AllRows(pairs)) < 1.0; ++step) {
    generator->TrainStep(pairs, AllRows(pairs));
  }
  return generator;
}

TEST(InstructionGenerator, OverfitsATinyDatasetToFullTokenAccuracy) {
  for (const GeneratorConfig& config : BothShapes()) {
    SCOPED_TRACE(GeneratorConfigToJson(config).dump());
    const PairSet pairs = TinyPairs(8);
    InstructionGenerator generator(config, Obs(), kVocab, kLength, 2);
    EXPECT_LT(generator.TokenAccuracy(pairs, AllRows(pairs)), 0.5);
    Overfit(&generator, pairs);
    EXPECT_DOUBLE_EQ(generator.TokenAccuracy(pairs, AllRows(pairs)), 1.0);
    // Greedy decoding then gives back each pair's instruction.
    const Descriptions d = generator.Greedy(pairs.start(0), pairs.end(0), pairs.size());
    for (int i = 0; i < pairs.size(); ++i) {
      EXPECT_EQ(d.count(i, 0), pairs.counts[i]);
      EXPECT_TRUE(std::equal(pairs.ids(i), pairs.ids(i) + kLength, d.ids(i, 0))) << "pair " << i;
    }
  }
}

TEST(InstructionGenerator, BeamOfWidthOneEqualsGreedyAndWiderBeamsAreSortedAndNoWorse) {
  for (const GeneratorConfig& config : BothShapes()) {
    SCOPED_TRACE(GeneratorConfigToJson(config).dump());
    const PairSet pairs = TinyPairs(8);
    InstructionGenerator generator(config, Obs(), kVocab, kLength, 3);
    for (int step = 0; step < 40; ++step) generator.TrainStep(pairs, AllRows(pairs));  // partly trained: ties unlikely
    const Descriptions greedy = generator.Greedy(pairs.start(0), pairs.end(0), 8);
    const Descriptions beam1 = generator.Beam(pairs.start(0), pairs.end(0), 8, 1, 1);
    const Descriptions beam4 = generator.Beam(pairs.start(0), pairs.end(0), 8, 4, 4);
    for (int i = 0; i < 8; ++i) {
      EXPECT_EQ(greedy.count(i, 0), beam1.count(i, 0));
      EXPECT_TRUE(std::equal(greedy.ids(i, 0), greedy.ids(i, 0) + kLength, beam1.ids(i, 0)));
      EXPECT_NEAR(greedy.log_prob(i, 0), beam1.log_prob(i, 0), 1e-4);
      EXPECT_GE(beam4.log_prob(i, 0), greedy.log_prob(i, 0) - 1e-4);
      for (int k = 1; k < 4; ++k) EXPECT_GE(beam4.log_prob(i, k - 1), beam4.log_prob(i, k));
    }
  }
}

TEST(InstructionGenerator, SaveThenLoadDecodesIdentically) {
  for (const GeneratorConfig& config : BothShapes()) {
    SCOPED_TRACE(GeneratorConfigToJson(config).dump());
    const PairSet pairs = TinyPairs(8);
    InstructionGenerator trained(config, Obs(), kVocab, kLength, 4);
    for (int step = 0; step < 30; ++step) trained.TrainStep(pairs, AllRows(pairs));
    InstructionGenerator loaded(config, Obs(), kVocab, kLength, 99);
    loaded.Deserialize(trained.Serialize());
    EXPECT_EQ(loaded.steps(), 30);
    const Descriptions a = trained.Beam(pairs.start(0), pairs.end(0), 8, 3, 3);
    const Descriptions b = loaded.Beam(pairs.start(0), pairs.end(0), 8, 3, 3);
    EXPECT_EQ(a.tokens, b.tokens);
    EXPECT_EQ(a.log_probs, b.log_probs);
  }
}

TEST(InstructionGenerator, RefusesBytesOfAnotherShapeOrNoArchive) {
  GeneratorConfig text;
  text.decoder = "text";
  InstructionGenerator small(text, Obs(), kVocab, kLength, 5);
  InstructionGenerator goal(GeneratorConfig{}, Obs(), kVocab, kLength, 5);
  EXPECT_THROW(goal.Deserialize(small.Serialize()), std::runtime_error);
  GeneratorConfig wide = text;
  wide.hidden = 64;
  InstructionGenerator other(wide, Obs(), kVocab, kLength, 5);
  EXPECT_THROW(other.Deserialize(small.Serialize()), std::runtime_error);
  GeneratorConfig with_pairs = text;
  with_pairs.pair_codes = true;
  InstructionGenerator paired(with_pairs, Obs(), kVocab, kLength, 5);
  EXPECT_THROW(paired.Deserialize(small.Serialize()), std::runtime_error);
  GeneratorConfig unfed = text;
  unfed.input_feeding = false;
  InstructionGenerator without_feeding(unfed, Obs(), kVocab, kLength, 5);
  EXPECT_THROW(without_feeding.Deserialize(small.Serialize()), std::runtime_error);
  EXPECT_THROW(small.Deserialize("not an archive"), std::runtime_error);
}

TEST(AchievementChecker, LearnsASeparableRuleAndSurvivesSaveAndLoad) {
  // Achieved when block 0 moved right; instructions are all the same.
  const int n = 64;
  std::vector<float> starts(n * Obs(), 0.0f), states(n * Obs(), 0.0f), labels(n);
  std::vector<int32_t> tokens(n * kLength, kPadId);
  for (int i = 0; i < n; ++i) {
    labels[i] = i % 2;
    states[i * Obs()] = (i % 2 ? 0.2f : -0.2f) + 0.001f * i;
    tokens[i * kLength] = kBosId;
    tokens[i * kLength + 1] = 5;
    tokens[i * kLength + 2] = kEosId;
  }
  AchievementChecker checker(GeneratorConfig{}, Obs(), kVocab, kLength, 6);
  for (int step = 0; step < 200; ++step) checker.TrainStep(starts.data(), states.data(), tokens.data(), labels.data(), n);
  std::vector<float> p(n), q(n);
  checker.Probabilities(starts.data(), states.data(), tokens.data(), n, p.data());
  for (int i = 0; i < n; ++i) EXPECT_EQ(p[i] > 0.5f, labels[i] > 0.5f) << "row " << i;
  AchievementChecker loaded(GeneratorConfig{}, Obs(), kVocab, kLength, 7);
  loaded.Deserialize(checker.Serialize());
  loaded.Probabilities(starts.data(), states.data(), tokens.data(), n, q.data());
  EXPECT_EQ(p, q);
}

}  // namespace
}  // namespace higher

namespace higher {
namespace {

// ---- the goal decoder: scores every goal of the scene, writes the best in a training phrasing ----

const Tokenizer& GrammarTokenizer() {
  static const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  return tokenizer;
}

// Scenes of `blocks` blocks (block b has colour b: red, green, blue, ...), added to `pairs`
// (whose rows may be larger); pair i moves block i % blocks by a different step, told text i.
void AddGoalPairs(PairSet* pairs, int blocks, const std::vector<std::string>& texts) {
  const int obs = ObservationSize(blocks);
  std::vector<int32_t> ids(GrammarTokenizer().max_length());
  for (size_t i = 0; i < texts.size(); ++i) {
    std::vector<float> start(obs, 0.0f), end;
    for (int b = 0; b < blocks; ++b) {
      start[b * kFloatsPerBlock] = b < 3 ? -0.2f + 0.2f * b : -0.1f + 0.2f * (b - 3);
      start[b * kFloatsPerBlock + 1] = b < 3 ? 0.0f : 0.2f;
      start[b * kFloatsPerBlock + 2 + b] = 1.0f;
    }
    end = start;
    end[(i % blocks) * kFloatsPerBlock + 1] += 0.05f * (1 + i);
    const int count = GrammarTokenizer().EncodePadded(texts[i], ids.data());
    pairs->Add(start.data(), end.data(), ids.data(), count, 0, obs);
  }
}

// Three blocks (red, green, blue).
PairSet GoalPairs(const std::vector<std::string>& texts) {
  PairSet pairs(ObservationSize(3), GrammarTokenizer().max_length());
  AddGoalPairs(&pairs, 3, texts);
  return pairs;
}

GoalKind KindOf(const std::string& text) { return Parse(text).goal.kind; }

TEST(GoalDecoder, LearnsEachPairsGoalAndWritesItInWordsTheGrammarParses) {
  const std::vector<std::string> texts = {"push the red block left of the blue block", "move the green cube into the centre",
                                          "slide the blue box near the red box", "put the red block in front of the green block"};
  const PairSet pairs = GoalPairs(texts);
  InstructionGenerator generator(GeneratorConfig{}, pairs.observation_size, GrammarTokenizer().vocab_size(),
                                 pairs.token_length, 3);
  generator.SetTokenizer(GrammarTokenizer());
  std::vector<int> rows = {0, 1, 2, 3};
  for (int step = 0; step < 400 && generator.TokenAccuracy(pairs, rows) < 1.0; ++step) generator.TrainStep(pairs, rows);
  ASSERT_EQ(generator.TokenAccuracy(pairs, rows), 1.0);
  const Descriptions greedy = generator.Greedy(pairs.start(0), pairs.end(0), 4);
  const Descriptions beam = generator.Beam(pairs.start(0), pairs.end(0), 4, 3, 3);
  for (int i = 0; i < 4; ++i) {
    SCOPED_TRACE(texts[i]);
    const std::string text = GrammarTokenizer().Decode(greedy.ids(i, 0), greedy.count(i, 0));
    const ParseResult said = Parse(text), told = Parse(texts[i]);
    ASSERT_TRUE(said.ok) << text;
    EXPECT_EQ(said.goal.kind, told.goal.kind) << text;
    if (told.goal.kind == GoalKind::kRegion) {
      EXPECT_EQ(said.goal, told.goal) << text;
    } else if (told.goal.kind == GoalKind::kNear) {
      EXPECT_TRUE(said.goal == told.goal || said.goal == Goal::MakeNear(told.goal.reference, told.goal.subject)) << text;
    } else {
      // The same fact, said either way round ("red left of blue" is "blue right of red").
      const bool same = said.goal == told.goal;
      const bool reversed = said.goal.subject == told.goal.reference && said.goal.reference == told.goal.subject &&
                            RelationDirection(said.goal.relation).dot(RelationDirection(told.goal.relation)) < 0;
      EXPECT_TRUE(same || reversed) << text;
    }
    // The goal it says it wrote is the one its text says (HigherRelabel reads it instead of parsing).
    ASSERT_EQ(greedy.goals.size(), 4u);
    EXPECT_EQ(GoalFromIndex(greedy.goals[i]), said.goal) << text;
    for (int k = 0; k < 3; ++k) {
      const ParseResult beam_said = Parse(GrammarTokenizer().Decode(beam.ids(i, k), beam.count(i, k)));
      ASSERT_TRUE(beam_said.ok);
      EXPECT_EQ(GoalFromIndex(beam.goals[i * 3 + k]), beam_said.goal);
    }
    // The best beam is the greedy goal; beams come best first.
    EXPECT_EQ(GrammarTokenizer().Decode(beam.ids(i, 0), beam.count(i, 0)), text);
    EXPECT_GE(beam.log_prob(i, 0), beam.log_prob(i, 1));
    EXPECT_GE(beam.log_prob(i, 1), beam.log_prob(i, 2));
    EXPECT_NEAR(beam.log_prob(i, 0), greedy.log_prob(i, 0), 1e-5);
  }
  // Saved and loaded, it decodes the same.
  InstructionGenerator loaded(GeneratorConfig{}, pairs.observation_size, GrammarTokenizer().vocab_size(),
                              pairs.token_length, 9);
  loaded.SetTokenizer(GrammarTokenizer());
  loaded.Deserialize(generator.Serialize());
  EXPECT_EQ(loaded.Greedy(pairs.start(0), pairs.end(0), 4).tokens, greedy.tokens);
}

// The goal decoder writes a goal in one of its training phrasings and tells which goal it
// wrote; HigherRelabel trusts that rather than parsing the text back. So every training
// phrasing of every goal, tokenized, must read back as that goal.
TEST(GoalDecoder, EveryPhrasingItWritesReadsBackAsItsGoal) {
  const InstructionTable table(GrammarTokenizer(), PhrasingSplit::kTrain);
  int checked = 0;
  for (int index = 0; index < kNumGoalIndices; ++index) {
    const Goal goal = GoalFromIndex(index);
    for (int p = 0; p < table.phrasings(goal); ++p) {
      int count = 0;
      const int32_t* ids = table.Tokens(goal, p, &count);
      const std::string text = GrammarTokenizer().Decode(ids, count);
      const ParseResult parsed = Parse(text);
      ASSERT_TRUE(parsed.ok) << text;
      EXPECT_EQ(parsed.goal, goal) << text;
      ++checked;
    }
  }
  EXPECT_GT(checked, kNumGoalIndices);
}

// Pairs whose instruction is empty (nothing was achieved) teach describe_nothing's candidate: the
// generator then writes the empty text for them and goals for the others. Without it, such rows
// do not train, and every description names a goal.
TEST(GoalDecoder, SaysNothingWhereItsDataSaysNothingWasAchieved) {
  const std::vector<std::string> texts = {"push the red block left of the blue block", "", "move the green cube into the centre", ""};
  const PairSet pairs = GoalPairs(texts);
  ASSERT_EQ(pairs.counts[1], 2) << "the empty instruction is BOS EOS";
  std::vector<int> rows = {0, 1, 2, 3};
  for (bool nothing : {true, false}) {
    SCOPED_TRACE(nothing);
    GeneratorConfig config;
    config.describe_nothing = nothing;
    InstructionGenerator generator(config, pairs.observation_size, GrammarTokenizer().vocab_size(), pairs.token_length, 3);
    generator.SetTokenizer(GrammarTokenizer());
    for (int step = 0; step < 400 && generator.TokenAccuracy(pairs, rows) < 1.0; ++step) generator.TrainStep(pairs, rows);
    ASSERT_EQ(generator.TokenAccuracy(pairs, rows), 1.0);
    const Descriptions greedy = generator.Greedy(pairs.start(0), pairs.end(0), 4);
    for (int i = 0; i < 4; ++i) {
      const std::string text = GrammarTokenizer().Decode(greedy.ids(i, 0), greedy.count(i, 0));
      if (nothing && texts[i].empty()) {
        EXPECT_EQ(greedy.count(i, 0), 2) << text;
        EXPECT_EQ(greedy.goals[i], -1) << "nothing names no goal";
      } else {
        EXPECT_TRUE(Parse(text).ok) << "row " << i << ": " << text;
      }
    }
  }
  // A generator saved without the candidate does not load into one with it.
  GeneratorConfig with, without;
  without.describe_nothing = false;
  InstructionGenerator a(with, pairs.observation_size, GrammarTokenizer().vocab_size(), pairs.token_length, 1);
  InstructionGenerator b(without, pairs.observation_size, GrammarTokenizer().vocab_size(), pairs.token_length, 1);
  EXPECT_THROW(a.Deserialize(b.Serialize()), std::runtime_error);
}

// The phrasing depends on the goal and the episode's start only: one episode's states that
// achieve the same goal get the same text (consistent_reward compares texts), other episodes
// other phrasings.
TEST(GoalDecoder, OneStartGivesOneGoalOnePhrasing) {
  const PairSet pairs = GoalPairs({"move the green cube into the centre", "move the green cube into the centre"});
  InstructionGenerator generator(GeneratorConfig{}, pairs.observation_size, GrammarTokenizer().vocab_size(),
                                 pairs.token_length, 4);
  generator.SetTokenizer(GrammarTokenizer());
  for (int step = 0; step < 300; ++step) generator.TrainStep(pairs, {0, 1});
  ASSERT_EQ(generator.TokenAccuracy(pairs, {0, 1}), 1.0);
  // Both rows share their start; their end states differ.
  const Descriptions d = generator.Greedy(pairs.start(0), pairs.end(0), 2);
  ASSERT_EQ(KindOf(GrammarTokenizer().Decode(d.ids(0, 0), d.count(0, 0))), GoalKind::kRegion);
  EXPECT_EQ(GrammarTokenizer().Decode(d.ids(0, 0), d.count(0, 0)), GrammarTokenizer().Decode(d.ids(1, 0), d.count(1, 0)));
  // Over many starts, more than one phrasing of the goal appears.
  std::set<std::string> texts;
  const int obs = pairs.observation_size;
  for (int s = 0; s < 20; ++s) {
    std::vector<float> start(pairs.start(0), pairs.start(0) + obs), end(pairs.end(0), pairs.end(0) + obs);
    start[0] += 0.001f * s;
    end[0] += 0.001f * s;
    const Descriptions one = generator.Greedy(start.data(), end.data(), 1);
    const std::string text = GrammarTokenizer().Decode(one.ids(0, 0), one.count(0, 0));
    if (Parse(text).ok && Parse(text).goal == Parse("move the green cube into the centre").goal) texts.insert(text);
  }
  EXPECT_GT(texts.size(), 1u);
}

// A relation is one fact said two ways; one start state always says it the same way (so that
// an episode's states agree), and other starts say it the other way too.
TEST(GoalDecoder, OneStartSaysARelationOneWayOtherStartsBothWays) {
  const PairSet pairs = GoalPairs({"push the red block left of the blue block"});
  InstructionGenerator generator(GeneratorConfig{}, pairs.observation_size, GrammarTokenizer().vocab_size(),
                                 pairs.token_length, 6);
  generator.SetTokenizer(GrammarTokenizer());
  for (int step = 0; step < 400 && generator.TokenAccuracy(pairs, {0}) < 1.0; ++step) generator.TrainStep(pairs, {0});
  const int obs = pairs.observation_size;
  std::set<Color> subjects;
  for (int s = 0; s < 30; ++s) {
    std::vector<float> start(pairs.start(0), pairs.start(0) + obs), ends;
    start[1] += 0.001f * s;
    for (int copy = 0; copy < 2; ++copy) {
      ends.insert(ends.end(), pairs.end(0), pairs.end(0) + obs);
      ends[copy * obs + 1] += 0.001f * s + 0.002f * copy;  // two states of one episode
    }
    const std::vector<float> starts = [&] { std::vector<float> two(start); two.insert(two.end(), start.begin(), start.end()); return two; }();
    const Descriptions d = generator.Greedy(starts.data(), ends.data(), 2);
    const std::string first = GrammarTokenizer().Decode(d.ids(0, 0), d.count(0, 0));
    EXPECT_EQ(first, GrammarTokenizer().Decode(d.ids(1, 0), d.count(1, 0)));
    const ParseResult said = Parse(first);
    ASSERT_TRUE(said.ok) << first;
    ASSERT_EQ(said.goal.kind, GoalKind::kRelation) << first;
    subjects.insert(said.goal.subject);
  }
  EXPECT_EQ(subjects, (std::set<Color>{Color::kRed, Color::kBlue})) << "red left of blue, and blue right of red";
}

// ---- any block count: no weight depends on it ----

// Whether a text names the goal `told` names, said either way round.
bool SameFact(const std::string& text, const std::string& told_text) {
  const ParseResult said = Parse(text), told = Parse(told_text);
  if (!said.ok || !told.ok) return false;
  return said.goal == told.goal || said.goal == OtherWayRound(told.goal) ||
         (told.goal.kind == GoalKind::kNear && said.goal == Goal::MakeNear(told.goal.reference, told.goal.subject));
}

// A generator made for 5 blocks is the one made for 3 with the same seed: its weights load into
// either, and on 3-block rows both describe alike.
TEST(GoalDecoder, AGeneratorForFiveBlocksIsTheOneForThree) {
  const PairSet pairs = GoalPairs({"push the red block left of the blue block", "move the green cube into the centre"});
  const int vocab = GrammarTokenizer().vocab_size(), L = pairs.token_length;
  InstructionGenerator three(GeneratorConfig{}, ObservationSize(3), vocab, L, 5);
  InstructionGenerator five(GeneratorConfig{}, ObservationSize(5), vocab, L, 5);
  three.SetTokenizer(GrammarTokenizer());
  five.SetTokenizer(GrammarTokenizer());
  three.Deserialize(five.Serialize());  // the same shapes
  const Descriptions a = three.Beam(pairs.start(0), pairs.end(0), 2, 4, 4);
  const Descriptions b = five.Beam(pairs.start(0), pairs.end(0), 2, 4, 4, ObservationSize(3));
  EXPECT_EQ(a.tokens, b.tokens);
  EXPECT_EQ(a.log_probs, b.log_probs);
}

// Pairs of 2, 3 and 5 blocks in one set train one generator; each scene is then described in its
// own blocks, so a 2-block scene never names a colour it lacks (a slot it does not have). The
// loss of a batch of several counts is each count's loss weighed by its rows.
TEST(GoalDecoder, LearnsFromPairsOfSeveralCountsAndDescribesEachInItsOwnBlocks) {
  const std::map<int, std::vector<std::string>> texts = {
      {2, {"push the red block left of the green block", "move the green cube into the centre"}},
      {3, {"slide the blue box near the red box", "move the red cube into the centre"}},
      {5, {"push the purple block behind the yellow block", "put the blue block in front of the green block",
           "move the yellow cube into the centre"}}};
  PairSet pairs(ObservationSize(5), GrammarTokenizer().max_length());
  std::map<int, std::vector<int>> rows_of;
  for (const auto& [blocks, told] : texts) {
    for (size_t i = 0; i < told.size(); ++i) rows_of[blocks].push_back(pairs.size() + static_cast<int>(i));
    AddGoalPairs(&pairs, blocks, told);
  }
  ASSERT_EQ(pairs.sizes.size(), 7u);
  EXPECT_EQ(pairs.row_size(0), ObservationSize(2));
  EXPECT_EQ(pairs.row_size(6), ObservationSize(5));
  EXPECT_EQ(pairs.start(0)[ObservationSize(2)], 0.0f) << "a smaller row is padded with zeros";
  std::vector<int> all(pairs.size());
  std::iota(all.begin(), all.end(), 0);

  GeneratorConfig config;
  config.augment_colours = false;  // the loss comparison draws no colour permutations
  const int vocab = GrammarTokenizer().vocab_size();
  auto fresh = [&] {
    auto generator = std::make_unique<InstructionGenerator>(config, ObservationSize(5), vocab, pairs.token_length, 7);
    generator->SetTokenizer(GrammarTokenizer());
    return generator;
  };
  double weighed = 0;
  for (const auto& [blocks, rows] : rows_of) weighed += fresh()->TrainStep(pairs, rows) * rows.size();
  EXPECT_NEAR(fresh()->TrainStep(pairs, all), weighed / pairs.size(), 1e-5);

  const auto generator = fresh();
  for (int step = 0; step < 400 && generator->TokenAccuracy(pairs, all) < 1.0; ++step) generator->TrainStep(pairs, all);
  ASSERT_EQ(generator->TokenAccuracy(pairs, all), 1.0);
  for (const auto& [blocks, rows] : rows_of) {
    const int size = ObservationSize(blocks);
    for (size_t i = 0; i < rows.size(); ++i) {
      const int row = rows[i];
      const Descriptions beam = generator->Beam(pairs.start(row), pairs.end(row), 1, 8, 8, size);
      const std::string best = GrammarTokenizer().Decode(beam.ids(0, 0), beam.count(0, 0));
      EXPECT_TRUE(SameFact(best, texts.at(blocks)[i])) << blocks << " blocks: " << best;
      for (int k = 0; k < beam.per_row; ++k) {
        if (beam.count(0, k) <= 2) continue;  // "nothing was achieved"
        const ParseResult parsed = Parse(GrammarTokenizer().Decode(beam.ids(0, k), beam.count(0, k)));
        ASSERT_TRUE(parsed.ok);
        EXPECT_LT(static_cast<int>(parsed.goal.subject), blocks);
        if (parsed.goal.kind != GoalKind::kRegion) {
          EXPECT_LT(static_cast<int>(parsed.goal.reference), blocks);
        }
      }
    }
  }
}

}  // namespace
}  // namespace higher
