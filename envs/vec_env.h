// A batch of block worlds stepped together, writing into buffers the caller owns.
// In a mixed world (several block counts) each env holds a world per count and each reset
// picks the one its seed draws; an observation then fills the start of its env's row, whose
// stride is the largest count's observation.
// With num_threads > 0 the batch is stepped by that many worker threads, and StepAsync lets
// the caller (e.g. a learner) work while the environments step.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "envs/block_world.h"

namespace higher {

class VecEnv {
 public:
  // num_threads 0: every call runs on the caller's thread.
  VecEnv(std::shared_ptr<const WorldModel> model, int num_envs, GoalSplit split,
         int num_threads = 0);
  VecEnv(WorldModels models, int num_envs, GoalSplit split, int num_threads = 0);
  ~VecEnv();
  VecEnv(const VecEnv&) = delete;
  VecEnv& operator=(const VecEnv&) = delete;

  int size() const { return static_cast<int>(worlds_.size()); }
  // The largest count's: a row of the observation buffers.
  int observation_size() const { return observation_size_; }
  int num_actions() const { return num_actions_; }
  // The world env `index` plays in now, and its own observation size.
  BlockWorld& env(int index) { return *worlds_[index][active_[index]]; }
  int observation_size(int index) const { return worlds_[index][active_[index]]->observation_size(); }
  // Makes the world of the seed's count env `index`'s (to set its sampler before a reset).
  BlockWorld& Select(int index, uint64_t seed);
  // A new episode in env `index` from its scene seed (the seed picks the count too).
  BlockWorld& Reset(int index, uint64_t seed, float* observation);

  // observations hold size() * observation_size() floats; results size() entries.
  void Reset(const uint64_t* seeds, float* observations);
  void Step(const int* actions, float* observations, StepResult* results);
  // Starts a Step and returns at once; the buffers must stay untouched until Wait().
  void StepAsync(const int* actions, float* observations, StepResult* results);
  void Wait();

 private:
  struct Job {
    const uint64_t* seeds = nullptr;  // a reset when set, else a step
    const int* actions = nullptr;
    float* observations = nullptr;
    StepResult* results = nullptr;
  };
  void Start(const Job& job);
  void RunRange(const Job& job, int begin, int end);
  void WorkerLoop(int worker);

  WorldModels models_;
  std::vector<std::vector<std::unique_ptr<BlockWorld>>> worlds_;  // [env][model]
  std::vector<int> active_;                                       // per env, its model now
  int observation_size_ = 0, num_actions_ = 0;
  int num_workers_ = 0;
  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  Job job_;
  uint64_t generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
};

}  // namespace higher
