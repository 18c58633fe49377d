// One learner update of the default network on a random batch, timed (prints JSON): the quick
// loop for learner speed work (docs/performance.md). `higher bench all` times the same update
// on a batch sampled from real replay, beside its raw limits.
//   ./build/bench_learner_update --updates 400 --rounds 5 [--encoders flat,bag,gru] [--blocks 2,3,4,5]
// With several block counts, one learner (a mixed world's: made for the largest) updates on a
// batch of each count in turn.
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
  int updates = 300, rounds = 5, batch_size = 128, hidden = higher::AgentConfig{}.hidden;
  std::vector<std::string> encoders = {"flat"};
  std::vector<int> block_counts = {3};
  CLI::App app{"Learner update timing on a random batch (prints JSON)"};
  app.add_option("--updates", updates, "Updates per round")->check(CLI::Range(1, 100000));
  app.add_option("--rounds", rounds, "Rounds (the median is printed)")->check(CLI::Range(1, 100));
  app.add_option("--batch", batch_size, "Batch size")->check(CLI::Range(1, 4096));
  app.add_option("--hidden", hidden, "Width of the state layers (agent.hidden)")->check(CLI::Range(8, 1024));
  app.add_option("--encoders", encoders, "Instruction encoders, timed in alternating rounds (comma-separated)")
      ->delimiter(',')
      ->check(CLI::IsMember({"flat", "bag", "gru"}));
  app.add_option("--blocks", block_counts, "Block counts of the batches, timed in alternating rounds (comma-separated)")
      ->delimiter(',')
      ->check(CLI::Range(2, higher::kMaxBlocks));
  CLI11_PARSE(app, argc, argv);
  if (encoders.size() > 1 && block_counts.size() > 1) {
    std::cerr << "bench_learner_update: give several --encoders or several --blocks, not both\n";
    return 2;
  }
  higher::UseOneComputeThread();

  // Random batches with the default world's shapes: 24 tokens per instruction, the given counts.
  constexpr int kTokens = 24, kVocab = 128;
  higher::AgentConfig config;
  config.batch_size = batch_size;
  config.hidden = hidden;
  std::mt19937 rng(0);
  std::uniform_real_distribution<float> uniform(-0.4f, 0.4f);
  auto random_batch = [&](int blocks) {
    higher::Batch batch;
    batch.Resize(batch_size, higher::ObservationSize(blocks), kTokens);
    for (float& x : batch.observations) x = uniform(rng);
    for (float& x : batch.next_observations) x = uniform(rng);
    for (int i = 0; i < batch_size; ++i) {
      batch.lengths[i] = 8 + static_cast<int>(rng() % 7);
      for (int t = 0; t < batch.lengths[i]; ++t) batch.tokens[i * kTokens + t] = 4 + static_cast<int32_t>(rng() % (kVocab - 4));
      batch.actions[i] = static_cast<int64_t>(rng() % (blocks * higher::kNumDirections));
      batch.returns[i] = rng() % 4 == 0 ? 1.0f : 0.0f;
      batch.discounts[i] = batch.returns[i] > 0 ? 0.0f : static_cast<float>(config.gamma);
    }
    return batch;
  };
  const int largest = *std::max_element(block_counts.begin(), block_counts.end());
  // The cases timed: each encoder on the first count, or the first encoder on each count.
  struct Case {
    std::string name;
    higher::Batch batch;
    std::unique_ptr<higher::Learner> learner;
  };
  std::vector<Case> cases;
  for (const std::string& encoder : encoders) {
    for (const int blocks : block_counts) {
      config.encoder = encoder;
      const std::string name = encoders.size() > 1 ? encoder : block_counts.size() > 1 ? "blocks" + std::to_string(blocks) : "";
      cases.push_back({name, random_batch(blocks),
                       std::make_unique<higher::Learner>(config, higher::ObservationSize(largest),
                                                         largest * higher::kNumDirections, kVocab, kTokens, 0,
                                                         std::vector<int32_t>{4, 5, 6, 7, 8})});
    }
  }

  // Rounds alternate between the cases, so that the machine's drift falls on all of them.
  std::vector<std::vector<double>> seconds(cases.size());
  for (int round = 0; round <= rounds; ++round) {
    for (size_t e = 0; e < cases.size(); ++e) {
      const auto start = std::chrono::steady_clock::now();
      for (int i = 0; i < updates; ++i) cases[e].learner->Update(cases[e].batch);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / updates;
      if (round > 0) seconds[e].push_back(s);  // round 0 warms up
    }
  }
  nlohmann::json out = {{"batch", batch_size}, {"hidden", hidden}, {"rounds", rounds}, {"updates_per_round", updates}};
  for (size_t e = 0; e < cases.size(); ++e) {
    std::sort(seconds[e].begin(), seconds[e].end());
    const double median = 1000 * seconds[e][seconds[e].size() / 2];
    const std::string prefix = cases[e].name.empty() ? "" : cases[e].name + "_";
    out[prefix + "update_ms_median"] = median;
    out[prefix + "update_ms_min"] = 1000 * seconds[e].front();
    if (e > 0) out[cases[e].name + "_over_" + cases[0].name] = median / out[cases[0].name + "_update_ms_median"].get<double>();
  }
  std::cout << out.dump() << "\n";
  return 0;
}
