#include "instruction_gen/models.h"

#include <gtest/gtest.h>

#include <cmath>

#include "envs/goal.h"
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
  GeneratorConfig blocks_only, blocks_fed, with_pairs, pair_offsets_only;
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
  InstructionGenerator small(GeneratorConfig{}, Obs(), kVocab, kLength, 5);
  GeneratorConfig wide;
  wide.hidden = 64;
  InstructionGenerator other(wide, Obs(), kVocab, kLength, 5);
  EXPECT_THROW(other.Deserialize(small.Serialize()), std::runtime_error);
  GeneratorConfig with_pairs;
  with_pairs.pair_codes = true;
  InstructionGenerator paired(with_pairs, Obs(), kVocab, kLength, 5);
  EXPECT_THROW(paired.Deserialize(small.Serialize()), std::runtime_error);
  GeneratorConfig unfed;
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
