#include "instruction_gen/offline.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "envs/config.h"
#include "envs/language.h"
#include "envs/goal.h"

namespace higher {
namespace {

// Red, green and blue blocks at the given positions.
WorldState Scene(Eigen::Vector2d red, Eigen::Vector2d green, Eigen::Vector2d blue) {
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kRed, Color::kGreen, Color::kBlue};
  state.positions = {red, green, blue};
  return state;
}

// At the start no block is near another; at the end red sits 7 cm left of blue (inside the
// cone, within the 12 cm limit), green far from both.
const WorldState kStart = Scene({-0.3, 0.0}, {0.3, 0.3}, {0.1, 0.0});
const WorldState kEnd = Scene({0.03, 0.0}, {0.3, 0.3}, {0.1, 0.0});

RelationError ErrorOf(const Goal& described, const WorldState& start = kStart, const WorldState& end = kEnd) {
  return ClassifyRelationError(EnvConfig{}, described, start, end).error;
}

TEST(RelationErrors, NameWhatIsWrongAgainstTheAchievedRelations) {
  const Color red = Color::kRed, green = Color::kGreen, blue = Color::kBlue;
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kRightOf, blue)), RelationError::kOppositeDirection);
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kBehind, blue)), RelationError::kPerpendicularDirection);
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(green, Relation::kLeftOf, blue)), RelationError::kWrongSubject);
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kLeftOf, green)), RelationError::kWrongReference);
  // "blue left of red": blue right of red was achieved, so the roles are mixed up.
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(blue, Relation::kLeftOf, red)), RelationError::kOppositeDirection);
  // Held at the start already: the end is the start.
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(red, Relation::kLeftOf, blue), kEnd, kEnd), RelationError::kHeldAtStart);
  // Nothing moved: no relation was achieved.
  EXPECT_EQ(ErrorOf(Goal::MakeRelation(green, Relation::kBehind, blue), kStart, kStart), RelationError::kNoneAchieved);
}

TEST(RelationErrors, MarkDescriptionsNearTheConeOrTheDistanceLimit) {
  const EnvConfig env;
  const Goal red_right_of_blue = Goal::MakeRelation(Color::kRed, Relation::kRightOf, Color::kBlue);
  // Red 13 cm right of blue: 1 cm past the distance limit.
  const WorldState just_too_far = Scene({0.23, 0.0}, {0.3, 0.3}, {0.1, 0.0});
  EXPECT_TRUE(ClassifyRelationError(env, red_right_of_blue, kStart, just_too_far).near_threshold);
  // Red 7 cm left of blue: far from both limits of "right of".
  EXPECT_FALSE(ClassifyRelationError(env, red_right_of_blue, kStart, kEnd).near_threshold);
}

// A set of several block counts keeps each row's size through its bytes and a generator
// directory's pairs.bin; a set of one count writes the bytes it always wrote (no sizes).
TEST(PairSet, PairsOfSeveralCountsKeepTheirSizesThroughBytesAndAGeneratorDirectory) {
  const int L = 4;
  PairSet one(ObservationSize(3), L), mixed(ObservationSize(5), L);
  std::vector<int32_t> ids = {kBosId, 5, kEosId, kPadId};
  for (int blocks : {3, 2, 5, 3}) {
    std::vector<float> start(ObservationSize(blocks), 0.25f * blocks), end(start.size(), -0.5f);
    mixed.Add(start.data(), end.data(), ids.data(), 3, 1, ObservationSize(blocks));
    if (blocks == 3) one.Add(start.data(), end.data(), ids.data(), 3, 1);
  }
  EXPECT_TRUE(one.sizes.empty());
  ASSERT_EQ(mixed.sizes, (std::vector<int16_t>{23, 16, 37, 23}));
  EXPECT_THROW(one.Add(mixed.start(2), mixed.end(2), ids.data(), 3, 1, ObservationSize(5)), std::logic_error);
  EXPECT_EQ(RowsBySize(mixed, {0, 1, 2, 3}), (std::vector<std::vector<int>>{{0, 3}, {1}, {2}}));
  EXPECT_EQ(RowsBySize(one, {1, 0}), (std::vector<std::vector<int>>{{1, 0}}));

  std::string bytes;
  PutPairs(&bytes, mixed, true);
  PairSet read(ObservationSize(5), L);
  ByteReader in(bytes, 0, "pairs");
  GetPairs(&in, &read, true);
  EXPECT_EQ(read.sizes, mixed.sizes);
  EXPECT_EQ(read.starts, mixed.starts);
  std::string one_bytes, one_with_flag;
  PutPairs(&one_bytes, one, false);
  PutPairs(&one_with_flag, one, true);
  EXPECT_EQ(one_with_flag.substr(0, one_bytes.size()), one_bytes);
  // A size that is no block count's observation is refused.
  PairSet bad = mixed;
  bad.sizes[1] = 17;
  std::string bad_bytes;
  PutPairs(&bad_bytes, bad, true);
  ByteReader bad_in(bad_bytes, 0, "pairs");
  PairSet bad_read(ObservationSize(5), L);
  EXPECT_THROW(GetPairs(&bad_in, &bad_read, true), std::runtime_error);

  // Through a generator directory trained on 2-5 blocks, the pairs come back with their sizes.
  const std::string dir = ::testing::TempDir() + "/mixed_generator_dir";
  std::filesystem::remove_all(dir);
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  EnvConfig env;
  env.num_blocks = 5;
  env.block_counts = {2, 3, 4, 5};
  const InstructionGenerator generator(GeneratorConfig{}, ObservationSize(5), tokenizer.vocab_size(), L, 1);
  SaveGeneratorDir(dir, GeneratorConfig{}, env, tokenizer, generator, nlohmann::json::object(), &mixed);
  const GeneratorDir loaded = LoadGeneratorDir(dir);
  EXPECT_EQ(loaded.block_counts, (std::vector<int>{2, 3, 4, 5}));
  EXPECT_EQ(loaded.num_blocks, 5);
  const PairSet back = PairsOfDir(loaded, L, "pairs.bin");
  EXPECT_EQ(back.sizes, mixed.sizes);
  EXPECT_EQ(back.ends, mixed.ends);
}

}  // namespace
}  // namespace higher
