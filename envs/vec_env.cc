#include "envs/vec_env.h"

#include <stdexcept>
#include <utility>

namespace higher {

VecEnv::VecEnv(std::shared_ptr<const WorldModel> model, int num_envs, GoalSplit split,
               int num_threads) {
  if (num_envs < 1) throw std::invalid_argument("VecEnv: num_envs must be at least 1");
  if (num_threads < 0) throw std::invalid_argument("VecEnv: num_threads must be 0 or more");
  for (int i = 0; i < num_envs; ++i) envs_.push_back(std::make_unique<BlockWorld>(model, split));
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

void VecEnv::RunRange(const Job& job, int begin, int end) {
  const int stride = observation_size();
  for (int i = begin; i < end; ++i) {
    if (job.seeds != nullptr) {
      envs_[i]->Reset(job.seeds[i], job.observations + i * stride);
    } else {
      envs_[i]->Step(job.actions[i], job.observations + i * stride, &job.results[i]);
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
