#include "agent/replay.h"

#include <cstring>
#include <stdexcept>

#include "base/bytes.h"

namespace higher {
namespace {

constexpr char kReplayMagic[8] = {'H', 'R', 'E', 'P', 'L', 'A', 'Y', '1'};
// The same, then each episode slot's observation size: a buffer of several block counts.
constexpr char kMixedReplayMagic[8] = {'H', 'R', 'E', 'P', 'L', 'A', 'Y', '2'};

}  // namespace

ReplayBuffer::ReplayBuffer(int capacity_states, int observation_size, int token_length)
    : capacity_(capacity_states),
      observation_size_(observation_size),
      token_length_(token_length),
      // Every episode takes at least two rows, so this many slots never run out.
      max_episodes_(capacity_states / 2 + 1),
      states_(static_cast<size_t>(capacity_states) * observation_size),
      actions_(capacity_states),
      rewards_(capacity_states),
      row_episode_(capacity_states, -1),
      slots_(max_episodes_),
      tokens_(static_cast<size_t>(max_episodes_) * token_length) {
  if (capacity_states < 2) throw std::invalid_argument("replay capacity must be at least 2 states");
}

const ReplayBuffer::EpisodeSlot* ReplayBuffer::Slot(int64_t id) const {
  if (id < 0) return nullptr;
  const EpisodeSlot& slot = slots_[id % max_episodes_];
  return slot.id == id ? &slot : nullptr;
}

SampleOptions SampleOptionsFor(const AgentConfig& c) {
  SampleOptions sample;
  sample.batch_size = c.batch_size;
  sample.strategy = c.strategy;
  sample.relabel_k = c.relabel_k;
  sample.n_step = c.n_step;
  sample.gamma = c.gamma;
  sample.success_reward = static_cast<float>(c.success_reward);
  sample.step_reward = static_cast<float>(c.step_reward);
  return sample;
}

size_t ReplayBuffer::bytes() const {
  return states_.size() * sizeof(float) + actions_.size() * sizeof(int) + rewards_.size() * sizeof(float) +
         row_episode_.size() * sizeof(int64_t) + slots_.size() * sizeof(EpisodeSlot) + tokens_.size() * sizeof(int32_t) +
         slot_observation_sizes_.size() * sizeof(int);
}

bool ReplayBuffer::Valid(int64_t id) const { return Slot(id) != nullptr; }

int64_t ReplayBuffer::valid_episodes() const {
  int64_t count = 0;
  for (const EpisodeSlot& slot : slots_) count += slot.id >= 0 ? 1 : 0;
  return count;
}

void ReplayBuffer::Invalidate(int64_t id) {
  EpisodeSlot& slot = slots_[id % max_episodes_];
  if (slot.id != id) return;
  for (int row = slot.start_row; row <= slot.start_row + slot.length; ++row) row_episode_[row] = -1;
  transitions_ -= slot.length;
  slot.id = -1;
}

int64_t ReplayBuffer::Add(const float* states, int length, const int* actions, const float* rewards,
                          bool terminated, const int32_t* tokens, int token_count, int episode_observation_size) {
  const int rows = length + 1;
  const int size = episode_observation_size > 0 ? episode_observation_size : observation_size_;
  if (size > observation_size_) {
    throw std::invalid_argument("replay: states of " + std::to_string(size) + " floats do not fit rows of " +
                                std::to_string(observation_size_));
  }
  if (length < 1 || rows > capacity_) {
    throw std::invalid_argument("replay: an episode of " + std::to_string(length) +
                                " steps does not fit a buffer of " + std::to_string(capacity_) + " states");
  }
  if (token_count < 1 || token_count > token_length_) {
    throw std::invalid_argument("replay: instruction of " + std::to_string(token_count) + " ids, buffer holds " +
                                std::to_string(token_length_));
  }
  // Wrap when the episode does not fit before the end; old episodes under the new rows go whole.
  if (write_row_ + rows > capacity_) write_row_ = 0;
  for (int row = write_row_; row < write_row_ + rows; ++row) {
    if (row_episode_[row] >= 0) Invalidate(row_episode_[row]);
  }
  const int64_t id = next_id_++;
  if (id >= max_episodes_) Invalidate(id - max_episodes_);  // the slot's previous tenant, if any

  // Copy rows (each state at the start of its row), actions, rewards and the instruction.
  if (size == observation_size_) {
    std::memcpy(states_.data() + static_cast<size_t>(write_row_) * observation_size_, states,
                sizeof(float) * rows * observation_size_);
  } else {
    for (int t = 0; t < rows; ++t) {
      float* row = states_.data() + static_cast<size_t>(write_row_ + t) * observation_size_;
      std::memcpy(row, states + static_cast<size_t>(t) * size, sizeof(float) * size);
      std::fill(row + size, row + observation_size_, 0.0f);
    }
  }
  if (size != observation_size_ && slot_observation_sizes_.empty()) slot_observation_sizes_.assign(max_episodes_, observation_size_);
  if (!slot_observation_sizes_.empty()) slot_observation_sizes_[id % max_episodes_] = size;
  std::memcpy(actions_.data() + write_row_, actions, sizeof(int) * length);
  std::memcpy(rewards_.data() + write_row_, rewards, sizeof(float) * length);
  for (int row = write_row_; row < write_row_ + rows; ++row) row_episode_[row] = id;
  EpisodeSlot& slot = slots_[id % max_episodes_];
  slot = {id, write_row_, length, terminated, token_count};
  int32_t* slot_tokens = tokens_.data() + static_cast<size_t>(id % max_episodes_) * token_length_;
  std::fill(slot_tokens, slot_tokens + token_length_, 0);
  std::memcpy(slot_tokens, tokens, sizeof(int32_t) * token_count);

  write_row_ += rows;
  filled_rows_ = std::max(filled_rows_, write_row_);
  transitions_ += length;
  return id;
}

EpisodeView ReplayBuffer::Episode(int64_t id) const {
  const EpisodeSlot* slot = Slot(id);
  if (slot == nullptr) throw std::out_of_range("replay: episode " + std::to_string(id) + " is not stored");
  EpisodeView view;
  view.id = id;
  view.length = slot->length;
  view.observation_size = SlotObservationSize(id);
  view.row_stride = observation_size_;
  view.states = states_.data() + static_cast<size_t>(slot->start_row) * observation_size_;
  view.actions = actions_.data() + slot->start_row;
  view.rewards = rewards_.data() + slot->start_row;
  view.terminated = slot->terminated;
  view.tokens = tokens_.data() + static_cast<size_t>(id % max_episodes_) * token_length_;
  view.token_count = slot->token_count;
  return view;
}

void ReplayBuffer::FillRow(const EpisodeView& episode, int t, const HindsightGoal* goal, RelabelSource* source,
                           const SampleOptions& options, Batch* batch, int row) const {
  const size_t obs = static_cast<size_t>(episode.observation_size);
  std::memcpy(batch->observations.data() + row * obs, episode.state(t), sizeof(float) * obs);
  batch->actions[row] = episode.actions[t];

  // n-step return under the goal: stop where it is satisfied (terminated) or the episode ends.
  double total = 0, discount = 1;
  int steps = 0;
  for (int i = 0; i < options.n_step && t + i < episode.length; ++i) {
    const int from = t + i;
    bool terminated;
    float reward;
    if (goal != nullptr) {
      terminated = source->Reached(episode, *goal, from + 1);
      reward = terminated ? options.success_reward : options.step_reward;
    } else {
      terminated = episode.terminated && from + 1 == episode.length;
      reward = episode.rewards[from];
    }
    total += discount * reward;
    discount *= options.gamma;
    steps = i + 1;
    if (terminated) {
      discount = 0;
      break;
    }
  }
  std::memcpy(batch->next_observations.data() + row * obs, episode.state(t + steps), sizeof(float) * obs);
  batch->returns[row] = static_cast<float>(total);
  batch->discounts[row] = static_cast<float>(discount);
  batch->imitable[row] = (goal != nullptr ? goal->goal_state > t : episode.terminated) ? 1.0f : 0.0f;

  const int32_t* tokens = goal != nullptr ? goal->tokens : episode.tokens;
  const int count = goal != nullptr ? goal->token_count : episode.token_count;
  std::copy_n(tokens, count, batch->tokens.data() + static_cast<size_t>(row) * token_length_);
  batch->lengths[row] = count;
}

void ReplayBuffer::Sample(const SampleOptions& options, RelabelSource* source, std::mt19937_64& rng,
                          Batch* batch) const {
  if (transitions_ == 0) throw std::logic_error("replay: sampling from an empty buffer");
  std::uniform_int_distribution<int> pick_row(0, filled_rows_ - 1);
  std::uniform_real_distribution<double> unit(0, 1);
  const double relabel_share = options.relabel_k / (options.relabel_k + 1.0);

  for (int row = 0; row < options.batch_size; ++row) {
    // A uniformly random stored transition: rows of final states and gaps are redrawn, and so
    // are rows of another block count than the batch's first.
    int64_t id;
    int t;
    for (;;) {
      const int r = pick_row(rng);
      id = row_episode_[r];
      if (id < 0) continue;
      if (row > 0 && SlotObservationSize(id) != batch->observation_size) continue;
      t = r - Slot(id)->start_row;
      if (t < Slot(id)->length) break;
    }
    const EpisodeView episode = Episode(id);
    if (row == 0) batch->Resize(options.batch_size, episode.observation_size, token_length_);

    // Hindsight: a goal state by the strategy, and the source's goal for it (always for an
    // unlabelled episode, whose tokens are BOS and EOS alone).
    HindsightGoal goal;
    bool relabel = false;
    const bool unlabelled = episode.token_count <= 2;
    if (source != nullptr && ((options.relabel_k > 0 && unit(rng) < relabel_share) || unlabelled)) {
      int goal_state = episode.length;  // final
      if (options.strategy == GoalStrategy::kFuture) {
        goal_state = std::uniform_int_distribution<int>(t + 1, episode.length)(rng);
      } else if (options.strategy == GoalStrategy::kEpisode) {
        goal_state = std::uniform_int_distribution<int>(1, episode.length)(rng);
      }
      relabel = source->Choose(episode, t, goal_state, rng, &goal);
    }
    FillRow(episode, t, relabel ? &goal : nullptr, source, options, batch, row);
    batch->relabelled += relabel ? 1 : 0;
  }
}

std::string ReplayBuffer::Serialize() const {
  const bool mixed = !slot_observation_sizes_.empty();
  std::string out(mixed ? kMixedReplayMagic : kReplayMagic, sizeof(kReplayMagic));
  out.reserve(sizeof(kReplayMagic) + 128 + bytes());  // one allocation: growing would hold two copies at once
  PutValue(&out, capacity_);
  PutValue(&out, observation_size_);
  PutValue(&out, token_length_);
  PutValue(&out, write_row_);
  PutValue(&out, filled_rows_);
  PutValue(&out, next_id_);
  PutValue(&out, transitions_);
  PutVector(&out, states_);
  PutVector(&out, actions_);
  PutVector(&out, rewards_);
  PutVector(&out, row_episode_);
  PutVector(&out, slots_);
  PutVector(&out, tokens_);
  if (mixed) PutVector(&out, slot_observation_sizes_);
  return out;
}

void ReplayBuffer::Deserialize(const std::string& bytes) {
  const bool mixed = bytes.size() >= sizeof(kReplayMagic) &&
                     std::memcmp(bytes.data(), kMixedReplayMagic, sizeof(kMixedReplayMagic)) == 0;
  if (bytes.size() < sizeof(kReplayMagic) ||
      (!mixed && std::memcmp(bytes.data(), kReplayMagic, sizeof(kReplayMagic)) != 0)) {
    throw std::runtime_error("not replay buffer bytes (bad magic)");
  }
  ByteReader in(bytes, sizeof(kReplayMagic), "replay buffer bytes");
  const int capacity = in.Get<int>(), observation_size = in.Get<int>(), token_length = in.Get<int>();
  if (capacity != capacity_ || observation_size != observation_size_ || token_length != token_length_) {
    throw std::runtime_error("replay buffer was saved with capacity " + std::to_string(capacity) +
                             ", observation size " + std::to_string(observation_size) + ", token length " +
                             std::to_string(token_length) + "; this run has " + std::to_string(capacity_) + ", " +
                             std::to_string(observation_size_) + ", " + std::to_string(token_length_));
  }
  write_row_ = in.Get<int>();
  filled_rows_ = in.Get<int>();
  next_id_ = in.Get<int64_t>();
  transitions_ = in.Get<int64_t>();
  in.GetVector(&states_, static_cast<int64_t>(states_.size()));
  in.GetVector(&actions_, static_cast<int64_t>(actions_.size()));
  in.GetVector(&rewards_, static_cast<int64_t>(rewards_.size()));
  in.GetVector(&row_episode_, static_cast<int64_t>(row_episode_.size()));
  in.GetVector(&slots_, static_cast<int64_t>(slots_.size()));
  in.GetVector(&tokens_, static_cast<int64_t>(tokens_.size()));
  slot_observation_sizes_.clear();
  if (mixed) in.GetVector(&slot_observation_sizes_, static_cast<int64_t>(max_episodes_));
}

}  // namespace higher
