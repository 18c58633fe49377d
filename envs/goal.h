// The symbolic side of the block world: colours, the state the oracle reads, and goals.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include <Eigen/Core>

namespace higher {

// The palette: each block of a scene has a distinct one of these colours.
enum class Color : uint8_t { kRed, kGreen, kBlue, kYellow, kPurple };
constexpr int kNumColors = 5;
constexpr int kMaxBlocks = kNumColors;
const char* ColorName(Color color);
// Returns false when name is not a palette colour.
bool ColorFromName(const std::string& name, Color* color);

// What the oracle needs of a scene. Positions in metres; the table's centre is the origin.
// Frame: the camera looks from the front (−y); left is −x, right +x, front −y, behind +y.
struct WorldState {
  int num_blocks = 0;
  std::array<Color, kMaxBlocks> colors{};
  std::array<Eigen::Vector2d, kMaxBlocks> positions{};
  Eigen::Vector2d pusher = Eigen::Vector2d::Zero();

  // Slot of the block with this colour, or -1 when the scene has none.
  int SlotOf(Color color) const;
};

// Observation layout, a contiguous float vector: for each block slot i,
// [x, y, one-hot colour (5)] at offset 7 i; then pusher [x, y] at offset 7 num_blocks.
constexpr int kFloatsPerBlock = 2 + kNumColors;
inline int ObservationSize(int num_blocks) { return num_blocks * kFloatsPerBlock + 2; }
// The block count of an observation of this size (the inverse of ObservationSize).
inline int BlockCountOf(int observation_size) { return (observation_size - 2) / kFloatsPerBlock; }
// Per observation float, a factor for networks that read observations: `position_scale` for
// block and pusher positions (metres within +-0.4), 1 for the one-hot colours.
std::vector<float> ObservationScale(int observation_size, float position_scale);
void EncodeObservation(const WorldState& state, float* observation);
// Decodes an observation; returns "" or what is wrong (bad one-hot, repeated colour, non-finite).
std::string DecodeObservation(const float* observation, int num_blocks, WorldState* state);

enum class GoalKind : uint8_t { kRelation, kRegion, kNear };
constexpr int kNumGoalKinds = 3;
const char* GoalKindName(GoalKind kind);  // "relation", "region", "near"

// Subject relative to reference: inside a cone around the direction and within a distance.
enum class Relation : uint8_t { kLeftOf, kRightOf, kInFrontOf, kBehind };
constexpr int kNumRelations = 4;
const char* RelationName(Relation relation);  // "left_of", "right_of", "in_front_of", "behind"
Eigen::Vector2d RelationDirection(Relation relation);

// The table cut 3 x 3; numbered front row first (−y), left to right (−x to +x).
enum class Region : uint8_t {
  kFrontLeftCorner, kFront, kFrontRightCorner,
  kLeftSide, kCentre, kRightSide,
  kBackLeftCorner, kBack, kBackRightCorner,
};
constexpr int kNumRegions = 9;
const char* RegionName(Region region);  // "front-left corner", ..., "centre", ...

// A structured instruction. Fields a kind does not use are left at their defaults,
// so == compares only what matters.
struct Goal {
  GoalKind kind = GoalKind::kRelation;
  Color subject = Color::kRed;
  Relation relation = Relation::kLeftOf;  // relation goals only
  Color reference = Color::kRed;          // relation and near goals
  Region region = Region::kFrontLeftCorner;  // region goals only

  static Goal MakeRelation(Color subject, Relation relation, Color reference);
  static Goal MakeRegion(Color subject, Region region);
  static Goal MakeNear(Color subject, Color reference);
  bool operator==(const Goal& other) const;
  bool operator!=(const Goal& other) const { return !(*this == other); }
};
// The same fact said the other way round: "B right of A" for "A left of B", "B near A" for
// "A near B"; a region goal itself.
Goal OtherWayRound(const Goal& goal);
// A compact, stable key: "relation:red:left_of:blue", "region:red:centre", "near:red:blue".
std::string GoalKey(const Goal& goal);

// A dense index over every goal the palette allows (some indices, e.g. a block relative to
// itself, name no goal): for tables of precomputed instruction tokens.
constexpr int kNumGoalIndices = 100 + 45 + 25;
int GoalIndex(const Goal& goal);
Goal GoalFromIndex(int index);

// Fixed goal split. About 20% of each kind's colour combinations are held out for
// evaluation (the rule is in goal.cc and docs/language.md); every word still occurs in training.
enum class GoalSplit { kTrain, kHeldout };
GoalSplit SplitOf(const Goal& goal);

}  // namespace higher
