// One learner update of the default network on a random batch, timed (prints JSON): the quick
// loop for learner speed work (docs/performance.md). `higher bench all` times the same update
// on a batch sampled from real replay, beside its raw limits.
//   ./build/bench_learner_update --updates 400 --rounds 5 [--encoders flat,bag,gru]
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "agent/learner.h"
#include "envs/block_world.h"
#include "envs/goal.h"

int main(int argc, char** argv) {
  int updates = 300, rounds = 5, batch_size = 128;
  std::vector<std::string> encoders = {"flat"};
  CLI::App app{"Learner update timing on a random batch (prints JSON)"};
  app.add_option("--updates", updates, "Updates per round")->check(CLI::Range(1, 100000));
  app.add_option("--rounds", rounds, "Rounds (the median is printed)")->check(CLI::Range(1, 100));
  app.add_option("--batch", batch_size, "Batch size")->check(CLI::Range(1, 4096));
  app.add_option("--encoders", encoders, "Instruction encoders, timed in alternating rounds (comma-separated)")
      ->delimiter(',')
      ->check(CLI::IsMember({"flat", "bag", "gru"}));
  CLI11_PARSE(app, argc, argv);
  higher::UseOneComputeThread();

  // A random batch with the default world's shapes: 3 blocks, 24 tokens per instruction.
  constexpr int kBlocks = 3, kTokens = 24, kVocab = 128;
  const int obs_size = higher::ObservationSize(kBlocks);
  const int num_actions = kBlocks * higher::kNumDirections;
  higher::AgentConfig config;
  config.batch_size = batch_size;
  std::mt19937 rng(0);
  std::uniform_real_distribution<float> uniform(-0.4f, 0.4f);
  higher::Batch batch;
  batch.Resize(batch_size, obs_size, kTokens);
  for (float& x : batch.observations) x = uniform(rng);
  for (float& x : batch.next_observations) x = uniform(rng);
  for (int i = 0; i < batch_size; ++i) {
    batch.lengths[i] = 8 + static_cast<int>(rng() % 7);
    for (int t = 0; t < batch.lengths[i]; ++t) batch.tokens[i * kTokens + t] = 4 + static_cast<int32_t>(rng() % (kVocab - 4));
    batch.actions[i] = static_cast<int64_t>(rng() % num_actions);
    batch.returns[i] = rng() % 4 == 0 ? 1.0f : 0.0f;
    batch.discounts[i] = batch.returns[i] > 0 ? 0.0f : static_cast<float>(config.gamma);
  }
  std::vector<std::unique_ptr<higher::Learner>> learners;
  for (const std::string& encoder : encoders) {
    config.encoder = encoder;
    learners.push_back(std::make_unique<higher::Learner>(config, obs_size, num_actions, kVocab, kTokens, 0,
                                                         std::vector<int32_t>{4, 5, 6, 7, 8}));
  }

  // Rounds alternate between the encoders, so that the machine's drift falls on all of them.
  std::vector<std::vector<double>> seconds(encoders.size());
  for (int round = 0; round <= rounds; ++round) {
    for (size_t e = 0; e < encoders.size(); ++e) {
      const auto start = std::chrono::steady_clock::now();
      for (int i = 0; i < updates; ++i) learners[e]->Update(batch);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / updates;
      if (round > 0) seconds[e].push_back(s);  // round 0 warms up
    }
  }
  nlohmann::json out = {{"batch", batch_size}, {"rounds", rounds}, {"updates_per_round", updates}};
  for (size_t e = 0; e < encoders.size(); ++e) {
    std::sort(seconds[e].begin(), seconds[e].end());
    const double median = 1000 * seconds[e][seconds[e].size() / 2];
    const std::string prefix = encoders.size() == 1 ? "" : encoders[e] + "_";
    out[prefix + "update_ms_median"] = median;
    out[prefix + "update_ms_min"] = 1000 * seconds[e].front();
    if (e > 0) out[encoders[e] + "_over_" + encoders[0]] = median / out[encoders[0] + "_update_ms_median"].get<double>();
  }
  std::cout << out.dump() << "\n";
  return 0;
}
