#include "envs/goal.h"

#include <cmath>

namespace higher {
namespace {

constexpr const char* kColorNames[kNumColors] = {"red", "green", "blue", "yellow", "purple"};
constexpr const char* kGoalKindNames[kNumGoalKinds] = {"relation", "region", "near"};
constexpr const char* kRelationNames[kNumRelations] = {"left_of", "right_of", "in_front_of",
                                                       "behind"};
constexpr const char* kRegionNames[kNumRegions] = {
    "front-left corner", "front",      "front-right corner", "left side", "centre",
    "right side",        "back-left corner", "back",         "back-right corner"};

}  // namespace

const char* ColorName(Color color) { return kColorNames[static_cast<int>(color)]; }

bool ColorFromName(const std::string& name, Color* color) {
  for (int c = 0; c < kNumColors; ++c) {
    if (name == kColorNames[c]) {
      *color = static_cast<Color>(c);
      return true;
    }
  }
  return false;
}

int WorldState::SlotOf(Color color) const {
  for (int slot = 0; slot < num_blocks; ++slot) {
    if (colors[slot] == color) return slot;
  }
  return -1;
}

void EncodeObservation(const WorldState& state, float* observation) {
  for (int slot = 0; slot < state.num_blocks; ++slot) {
    float* block = observation + slot * kFloatsPerBlock;
    block[0] = static_cast<float>(state.positions[slot].x());
    block[1] = static_cast<float>(state.positions[slot].y());
    for (int c = 0; c < kNumColors; ++c) block[2 + c] = 0.0f;
    block[2 + static_cast<int>(state.colors[slot])] = 1.0f;
  }
  float* pusher = observation + state.num_blocks * kFloatsPerBlock;
  pusher[0] = static_cast<float>(state.pusher.x());
  pusher[1] = static_cast<float>(state.pusher.y());
}

std::string DecodeObservation(const float* observation, int num_blocks, WorldState* state) {
  if (num_blocks < 1 || num_blocks > kMaxBlocks) {
    return "num_blocks " + std::to_string(num_blocks) + " outside 1.." + std::to_string(kMaxBlocks);
  }
  for (int i = 0; i < ObservationSize(num_blocks); ++i) {
    if (!std::isfinite(observation[i])) return "value " + std::to_string(i) + " is not finite";
  }
  state->num_blocks = num_blocks;
  unsigned seen_colors = 0;
  for (int slot = 0; slot < num_blocks; ++slot) {
    const float* block = observation + slot * kFloatsPerBlock;
    state->positions[slot] = {block[0], block[1]};
    // Exactly one colour entry is 1, the others 0.
    int color = -1;
    for (int c = 0; c < kNumColors; ++c) {
      if (block[2 + c] == 1.0f && color < 0) {
        color = c;
      } else if (block[2 + c] != 0.0f) {
        return "block " + std::to_string(slot) + ": colour is not one-hot";
      }
    }
    if (color < 0) return "block " + std::to_string(slot) + ": colour is not one-hot";
    if (seen_colors & (1u << color)) {
      return "block " + std::to_string(slot) + ": colour " + kColorNames[color] + " repeated";
    }
    seen_colors |= 1u << color;
    state->colors[slot] = static_cast<Color>(color);
  }
  const float* pusher = observation + num_blocks * kFloatsPerBlock;
  state->pusher = {pusher[0], pusher[1]};
  return "";
}

const char* GoalKindName(GoalKind kind) { return kGoalKindNames[static_cast<int>(kind)]; }
const char* RelationName(Relation relation) { return kRelationNames[static_cast<int>(relation)]; }
const char* RegionName(Region region) { return kRegionNames[static_cast<int>(region)]; }

Eigen::Vector2d RelationDirection(Relation relation) {
  switch (relation) {
    case Relation::kLeftOf: return {-1, 0};
    case Relation::kRightOf: return {1, 0};
    case Relation::kInFrontOf: return {0, -1};
    case Relation::kBehind: return {0, 1};
  }
  return {0, 0};
}

Goal Goal::MakeRelation(Color subject, Relation relation, Color reference) {
  Goal goal;
  goal.kind = GoalKind::kRelation;
  goal.subject = subject;
  goal.relation = relation;
  goal.reference = reference;
  return goal;
}

Goal Goal::MakeRegion(Color subject, Region region) {
  Goal goal;
  goal.kind = GoalKind::kRegion;
  goal.subject = subject;
  goal.region = region;
  return goal;
}

Goal Goal::MakeNear(Color subject, Color reference) {
  Goal goal;
  goal.kind = GoalKind::kNear;
  goal.subject = subject;
  goal.reference = reference;
  return goal;
}

bool Goal::operator==(const Goal& other) const {
  if (kind != other.kind || subject != other.subject) return false;
  switch (kind) {
    case GoalKind::kRelation: return relation == other.relation && reference == other.reference;
    case GoalKind::kRegion: return region == other.region;
    case GoalKind::kNear: return reference == other.reference;
  }
  return false;
}

Goal OtherWayRound(const Goal& goal) {
  static constexpr Relation kInverse[kNumRelations] = {Relation::kRightOf, Relation::kLeftOf, Relation::kBehind,
                                                       Relation::kInFrontOf};
  switch (goal.kind) {
    case GoalKind::kRelation:
      return Goal::MakeRelation(goal.reference, kInverse[static_cast<int>(goal.relation)], goal.subject);
    case GoalKind::kNear: return Goal::MakeNear(goal.reference, goal.subject);
    case GoalKind::kRegion: return goal;
  }
  return goal;
}

std::string GoalKey(const Goal& goal) {
  std::string key = std::string(GoalKindName(goal.kind)) + ":" + ColorName(goal.subject) + ":";
  switch (goal.kind) {
    case GoalKind::kRelation:
      return key + RelationName(goal.relation) + ":" + ColorName(goal.reference);
    case GoalKind::kRegion: {
      std::string region = RegionName(goal.region);
      for (char& ch : region) {
        if (ch == ' ' || ch == '-') ch = '_';
      }
      return key + region;
    }
    case GoalKind::kNear: return key + ColorName(goal.reference);
  }
  return key;
}

int GoalIndex(const Goal& goal) {
  const int s = static_cast<int>(goal.subject);
  const int r = static_cast<int>(goal.reference);
  switch (goal.kind) {
    case GoalKind::kRelation: return (s * kNumColors + r) * kNumRelations + static_cast<int>(goal.relation);
    case GoalKind::kRegion: return 100 + s * kNumRegions + static_cast<int>(goal.region);
    case GoalKind::kNear: return 145 + s * kNumColors + r;
  }
  return -1;
}

Goal GoalFromIndex(int index) {
  if (index < 100) {
    return Goal::MakeRelation(static_cast<Color>(index / 20), static_cast<Relation>(index % 4),
                              static_cast<Color>(index / 4 % 5));
  }
  if (index < 145) {
    return Goal::MakeRegion(static_cast<Color>((index - 100) / 9), static_cast<Region>((index - 100) % 9));
  }
  return Goal::MakeNear(static_cast<Color>((index - 145) / 5), static_cast<Color>((index - 145) % 5));
}

// Held out: combinations whose index sum below is 0 mod 5. With 5 colours this picks exactly
// 16 of 80 relation goals, 9 of 45 region goals and 4 of 20 near goals (20% each), and leaves
// every colour, relation and region in training many times over (tests/envs/goal_test.cc).
GoalSplit SplitOf(const Goal& goal) {
  const int s = static_cast<int>(goal.subject);
  const int r = static_cast<int>(goal.reference);
  int sum = 0;
  switch (goal.kind) {
    case GoalKind::kRelation: sum = s + 2 * r + 3 * static_cast<int>(goal.relation) + 1; break;
    case GoalKind::kRegion: sum = s + static_cast<int>(goal.region); break;
    case GoalKind::kNear: sum = s + 2 * r; break;
  }
  return sum % 5 == 0 ? GoalSplit::kHeldout : GoalSplit::kTrain;
}

std::vector<float> ObservationScale(int observation_size, float position_scale) {
  std::vector<float> scale(observation_size, 1.0f);
  const int num_blocks = (observation_size - 2) / kFloatsPerBlock;
  for (int i = 0; i < num_blocks; ++i) scale[i * kFloatsPerBlock] = scale[i * kFloatsPerBlock + 1] = position_scale;
  scale[observation_size - 2] = scale[observation_size - 1] = position_scale;
  return scale;
}

}  // namespace higher
