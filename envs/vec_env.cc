#include "envs/vec_env.h"

#include <algorithm>
#include <stdexcept>
#include <utility>

namespace higher {

VecEnv::VecEnv(std::shared_ptr<const WorldModel> model, int num_envs, GoalSplit split,
               int num_threads)
    : VecEnv(WorldModels{std::move(model)}, num_envs, split, num_threads) {}

VecEnv::VecEnv(WorldModels models, int num_envs, GoalSplit split, int num_threads) : models_(std::move(models)) {
  if (num_envs < 1) throw std::invalid_argument("VecEnv: num_envs must be at least 1");
  if (num_threads < 0) throw std::invalid_argument("VecEnv: num_threads must be 0 or more");
  if (models_.empty()) throw std::invalid_argument("VecEnv: no world model");
  worlds_.resize(num_envs);
  active_.assign(num_envs, static_cast<int>(models_.size()) - 1);
  for (auto& worlds : worlds_) {
    for (const auto& model : models_) worlds.push_back(std::make_unique<BlockWorld>(model, split));
  }
  for (const auto& world : worlds_[0]) {
    observation_size_ = std::max(observation_size_, world->observation_size());
    num_actions_ = std::max(num_actions_, world->num_actions());
  }
  num_workers_ = std::min(num_threads, num_envs);
  for (int worker = 0; worker < num_workers_; ++worker) {
    workers_.emplace_back(&VecEnv::WorkerLoop, this, worker);
  }
}

VecEnv::~VecEnv() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& worker : workers_) worker.join();
}

BlockWorld& VecEnv::Select(int index, uint64_t seed) {
  active_[index] = ModelForEpisode(models_, seed);
  return env(index);
}

BlockWorld& VecEnv::Reset(int index, uint64_t seed, float* observation) {
  BlockWorld& world = Select(index, seed);
  world.Reset(seed, observation);
  return world;
}

void VecEnv::RunRange(const Job& job, int begin, int end) {
  const int stride = observation_size();
  for (int i = begin; i < end; ++i) {
    if (job.seeds != nullptr) {
      Reset(i, job.seeds[i], job.observations + i * stride);
    } else {
      env(i).Step(job.actions[i], job.observations + i * stride, &job.results[i]);
    }
  }
}

void VecEnv::Start(const Job& job) {
  if (num_workers_ == 0) {
    RunRange(job, 0, size());
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = job;
    pending_ = num_workers_;
    ++generation_;
  }
  start_.notify_all();
}

void VecEnv::Wait() {
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [&] { return pending_ == 0; });
  // A worker's exception (e.g. an invalid action) surfaces on the caller's thread.
  if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

void VecEnv::WorkerLoop(int worker) {
  // Each worker owns a fixed contiguous slice of the batch.
  const int begin = worker * size() / num_workers_;
  const int end = (worker + 1) * size() / num_workers_;
  uint64_t seen = 0;
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    start_.wait(lock, [&] { return stop_ || generation_ != seen; });
    if (stop_) return;
    seen = generation_;
    const Job job = job_;
    lock.unlock();
    std::exception_ptr error;
    try {
      RunRange(job, begin, end);
    } catch (...) {
      error = std::current_exception();
    }
    lock.lock();
    if (error && !error_) error_ = error;
    if (--pending_ == 0) done_.notify_all();
  }
}

void VecEnv::Reset(const uint64_t* seeds, float* observations) {
  Job job;
  job.seeds = seeds;
  job.observations = observations;
  Start(job);
  Wait();
}

void VecEnv::StepAsync(const int* actions, float* observations, StepResult* results) {
  Job job;
  job.actions = actions;
  job.observations = observations;
  job.results = results;
  Start(job);
}

void VecEnv::Step(const int* actions, float* observations, StepResult* results) {
  StepAsync(actions, observations, results);
  Wait();
}

}  // namespace higher
