// A batch of block worlds stepped together, writing into buffers the caller owns.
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
  ~VecEnv();
  VecEnv(const VecEnv&) = delete;
  VecEnv& operator=(const VecEnv&) = delete;

  int size() const { return static_cast<int>(envs_.size()); }
  int observation_size() const { return envs_[0]->observation_size(); }
  int num_actions() const { return envs_[0]->num_actions(); }
  BlockWorld& env(int index) { return *envs_[index]; }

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

  std::vector<std::unique_ptr<BlockWorld>> envs_;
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
