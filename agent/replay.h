// Episodic replay with hindsight relabelling at sample time.
//
// Storage is contiguous: states in one ring of rows (an episode of T steps takes T + 1
// consecutive rows), actions and rewards beside them, and each episode's instruction tokens
// once, in a ring of episode slots. Writing over any row of an old episode invalidates that
// episode whole. terminated (the goal held) is kept apart from truncation: both end an
// episode, only terminated stops bootstrapping.
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "agent/batch.h"
#include "agent/config.h"

namespace higher {

// A stored episode, read-only.
struct EpisodeView {
  int64_t id = -1;
  int length = 0;                 // T transitions
  int observation_size = 0;       // its own block count's
  int row_stride = 0;             // floats from one state to the next (0: observation_size)
  const float* states = nullptr;  // T + 1 rows
  const int* actions = nullptr;   // T
  const float* rewards = nullptr; // T, under the episode's own instruction
  bool terminated = false;        // its last step satisfied its instruction
  const int32_t* tokens = nullptr;  // its instruction, token_length ids
  int token_count = 0;              // BOS and EOS included
  const float* state(int t) const {
    return states + static_cast<size_t>(t) * (row_stride > 0 ? row_stride : observation_size);
  }
};

// A replacement goal for hindsight, chosen for one state of an episode.
struct HindsightGoal {
  const int32_t* tokens = nullptr;  // token_length ids, padded with 0
  int token_count = 0;
  int goal_state = 0;               // the state index it was chosen for
  int64_t label = 0;                // the source's own handle (e.g. a goal index)
};

// A description a learned source wrote for state `state` of an episode, of what changed since
// state `from_state`.
struct IssuedLabel {
  int64_t episode = -1;
  int state = 0;
  int from_state = 0;
  std::vector<int32_t> tokens;  // BOS ... EOS, unpadded
};

// Where relabelled goals come from: none, the oracle, or (later) the learned generator.
// The replay buffer knows only this interface: a source that has no oracle cannot reach one.
class RelabelSource {
 public:
  virtual ~RelabelSource() = default;
  // A goal achieved at state goal_state of the episode, and (where the source can tell) not
  // yet at from_state, the transition's start; false when it has none to offer.
  virtual bool Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
                      HindsightGoal* goal) = 0;
  // Whether arriving at state `state` reaches that goal (which ends the relabelled episode).
  virtual bool Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) = 0;
  // The index (GoalIndex) of the goal a chosen label says, or -1 when the source cannot tell.
  virtual int SaidGoalIndex(const EpisodeView& /*episode*/, const HindsightGoal& /*goal*/) { return -1; }
  // Called once when an episode is stored (a generator labels it here, in one batch). It may
  // run on the actor's thread while the learner samples, so what it makes reaches Choose and
  // Reached only at Publish(), which the training loop calls while nothing samples.
  virtual void OnEpisodeStored(const EpisodeView& /*episode*/) {}
  virtual void Publish() {}
  // Called once per actor step, on the actor's thread: a slice of the source's own work (a
  // learned source's training), so that it never holds the learner up for long.
  virtual void Work() {}

  // Telemetry and checkpoints, for sources that learn (the defaults suit fixed ones).
  // Descriptions issued since the last call, so the training loop can measure them.
  virtual void TakeIssued(std::vector<IssuedLabel>* /*labels*/) {}
  virtual nlohmann::json Stats() const { return nlohmann::json::object(); }
  virtual std::string Serialize() const { return ""; }
  virtual void Deserialize(const std::string& /*bytes*/) {}
  // Writes what the source learnt beside a checkpoint, into the run directory.
  virtual void Export(const std::string& /*run_dir*/) const {}
};

struct SampleOptions {
  int batch_size = 128;
  GoalStrategy strategy = GoalStrategy::kFuture;
  int relabel_k = 4;  // share relabelled: k / (k + 1)
  int n_step = 1;
  double gamma = 0.5;
  float success_reward = 1;  // relabelled rewards: on reaching the goal ...
  float step_reward = 0;     // ... and on every other step
};
// The sampling settings of an agent config.
SampleOptions SampleOptionsFor(const AgentConfig& config);

// Episodes of several block counts (a mixed world) share one buffer: a row holds the largest
// count's observation, and an episode of fewer blocks fills the start of its rows. A batch holds
// one count (that of its first row, drawn like any row, so counts come in proportion to their
// transitions): the network's slots then need no padding and no mask (docs/performance.md).
class ReplayBuffer {
 public:
  // observation_size: the largest a stored episode may have.
  ReplayBuffer(int capacity_states, int observation_size, int token_length);

  // Stores a finished episode: T + 1 states, T actions and rewards; returns its id. Its states
  // have `episode_observation_size` floats each (0: the buffer's own).
  int64_t Add(const float* states, int length, const int* actions, const float* rewards,
              bool terminated, const int32_t* tokens, int token_count, int episode_observation_size = 0);

  // A batch of transitions; with a source, a share k/(k+1) of rows is relabelled by it.
  // `future` draws the goal state uniformly from t+1 .. T: the current transition's own
  // next state may be chosen (as in SB3), a state before the transition never.
  void Sample(const SampleOptions& options, RelabelSource* source, std::mt19937_64& rng, Batch* batch) const;

  bool Valid(int64_t id) const;
  EpisodeView Episode(int64_t id) const;  // id must be Valid
  int64_t transitions() const { return transitions_; }
  int64_t episodes_stored() const { return next_id_; }
  int64_t valid_episodes() const;
  int observation_size() const { return observation_size_; }
  int token_length() const { return token_length_; }
  int capacity() const { return capacity_; }
  // Bytes the buffer holds in memory (allocated at construction, whatever is stored).
  size_t bytes() const;

  // Whole contents as bytes (for checkpoints), and back; Deserialize checks the shape.
  std::string Serialize() const;
  void Deserialize(const std::string& bytes);  // throws std::runtime_error

 private:
  struct EpisodeSlot {
    int64_t id = -1;  // -1: empty or invalidated
    int start_row = 0;
    int length = 0;
    bool terminated = false;
    int token_count = 0;
  };
  const EpisodeSlot* Slot(int64_t id) const;
  void Invalidate(int64_t id);
  // The transition at t with a goal: fills one batch row.
  void FillRow(const EpisodeView& episode, int t, const HindsightGoal* goal, RelabelSource* source,
               const SampleOptions& options, Batch* batch, int row) const;

  int capacity_;
  int observation_size_;
  int token_length_;
  int max_episodes_;
  std::vector<float> states_;        // capacity_ x observation_size_
  std::vector<int> actions_;         // per row (the action taken from that state)
  std::vector<float> rewards_;
  std::vector<int64_t> row_episode_; // episode id owning each row, -1 when none
  std::vector<EpisodeSlot> slots_;   // max_episodes_ slots, episode id % max_episodes_
  std::vector<int32_t> tokens_;      // max_episodes_ x token_length_
  int write_row_ = 0;
  int filled_rows_ = 0;              // rows ever written (sampling range)
  int64_t next_id_ = 0;
  int64_t transitions_ = 0;          // valid transitions stored
  // Per episode slot, its observation size: empty until an episode of another size than the
  // buffer's own is stored (then checkpoints record it too).
  std::vector<int> slot_observation_sizes_;
  int SlotObservationSize(int64_t id) const {
    return slot_observation_sizes_.empty() ? observation_size_ : slot_observation_sizes_[id % max_episodes_];
  }
};

}  // namespace higher
