// The double-DQN learner: online and target Q-networks, Adam, target updates. For the default
// network the update's loss and gradients come from blocks_kernel.h, other shapes use torch's
// autograd. The header has no torch in it (torch stays in learner.cc, q_network.cc and
// throughput.cc), so the training loop, the CLI and most tests compile fast.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "agent/batch.h"
#include "agent/config.h"

namespace higher {

struct UpdateStats {
  float loss = 0;
  float mean_q = 0;     // mean Q(s, a) of the batch
  bool finite = true;   // false: the update was skipped (non-finite loss or Q)
};

class Learner {
 public:
  // colour_tokens: the colour words' token ids in Color order (ColourTokenIds), needed by
  // agent.colour_free_code; may be empty otherwise.
  Learner(const AgentConfig& config, int observation_size, int num_actions, int vocab_size,
          int token_length, uint64_t seed, std::vector<int32_t> colour_tokens = {});
  ~Learner();
  Learner(const Learner&) = delete;
  Learner& operator=(const Learner&) = delete;

  // Q-values [n x num_actions] of the online network. The blocks network reads any block count:
  // `observation_size` (0: the learner's own) gives the rows' count, and num_actions is then
  // that count x its pushes per block (ActionsFor).
  void QValues(const float* observations, const int32_t* tokens, const int32_t* lengths, int n,
               int token_length, float* q, int observation_size = 0) const;
  // Greedy actions (argmax Q) for n rows.
  void GreedyActions(const float* observations, const int32_t* tokens, const int32_t* lengths,
                     int n, int token_length, int* actions, int observation_size = 0) const;

  // A batch may hold any block count the network reads (its observation_size says which).
  UpdateStats Update(const Batch& batch);
  // The batch's loss (agent.loss) and its gradient over the online network's parameters, in
  // Weights()' order, without a step: for checks of the update's gradient.
  UpdateStats LossAndGradient(const Batch& batch, std::vector<float>* gradient);
  // Data-parallel training: each update's gradient is summed over `ranks` processes by `sum`
  // (in place, the same on every rank) and divided by ranks before the optimizer steps.
  void SumGradientsWith(std::function<void(float*, int64_t)> sum, int ranks);
  int64_t updates() const;
  // Makes this learner's online network a copy of other's (same config and shapes): an actor
  // acting on its own thread keeps such a copy, refreshed between learner updates.
  void CopyOnlineFrom(const Learner& other);

  // The online then the target network's parameters, as one copy: ranks of a data-parallel run
  // compare them (Serialize's bytes differ between processes: Adam's state is keyed by address).
  std::vector<float> Weights() const;
  // Sets the online network's parameters (the first half of Weights()).
  void SetOnlineWeights(const std::vector<float>& weights);

  // Networks, optimizer and update count as bytes (a torch archive), and back.
  std::string Serialize() const;
  void Deserialize(const std::string& bytes);  // throws std::runtime_error on bad bytes

  int num_actions() const;
  int observation_size() const;
  // The actions of a row of this observation size; throws std::invalid_argument for a size the
  // network cannot read (another count for the MLP state network, or not a block world's).
  int ActionsFor(int observation_size) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Greedy actions for rows of several block counts (a mixed world's envs): row i starts at
// observations + i * stride and has observation_sizes[i] floats. One forward per count.
void GreedyActionsByRow(const Learner& learner, const float* observations, int stride, const int* observation_sizes,
                        const int32_t* tokens, const int32_t* lengths, int n, int token_length, int* actions);

// One torch thread (and one OpenBLAS thread): for these small networks more threads ran
// 4x slower on a 2-core machine, and the other core steps the environments.
void UseOneComputeThread();

}  // namespace higher
