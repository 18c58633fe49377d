// One learner update of the default network on a random batch, timed (prints JSON): the quick
// loop for learner speed work (docs/performance.md). `higher bench all` times the same update
// on a batch sampled from real replay, beside its raw limits.
//   ./build/bench_learner_update --updates 400 --rounds 5 [--encoders flat,bag,gru] [--blocks 2,3,4,5] [--products]
// With several block counts, one learner (a mixed world's: made for the largest) updates on a
// batch of each count in turn. --products also times, in rounds of their own, each matrix
// product of the update (the blocks kernel's cblas_sgemm calls, caught by this program's own
// cblas_sgemm, which times them and passes them on), against a bare 512x512 product: how near
// the products alone come to the core's peak, and what the rest of the update costs; and each
// shape of product apart (products.by_shape, the dearest first).
#include <CLI/CLI.hpp>
#include <cblas.h>
#include <dlfcn.h>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "agent/learner.h"
#include "envs/block_world.h"
#include "envs/goal.h"

namespace {

// One shape of product: whether A and B are transposed (row-major, as the kernel calls them), m, n, k.
using ProductShape = std::tuple<bool, bool, int, int, int>;
struct ShapeTally {
  double seconds = 0, calls = 0;
};

// While `timing` is set, each product's seconds and float operations add up here, in all and by
// shape (the shapes over every timed round).
struct ProductTally {
  bool timing = false;
  double seconds = 0, flops = 0;
  std::map<ProductShape, ShapeTally> by_shape;
} g_products;

using SgemmFunction = void (*)(CBLAS_LAYOUT, CBLAS_TRANSPOSE, CBLAS_TRANSPOSE, CBLAS_INT, CBLAS_INT, CBLAS_INT, float,
                               const float*, CBLAS_INT, const float*, CBLAS_INT, float, float*, CBLAS_INT);
SgemmFunction OpenBlasSgemm() {
  static const SgemmFunction next = reinterpret_cast<SgemmFunction>(dlsym(RTLD_NEXT, "cblas_sgemm"));
  return next;
}

}  // namespace

// The kernel's products land here (this definition is linked before OpenBLAS's), then in OpenBLAS.
extern "C" void cblas_sgemm(CBLAS_LAYOUT order, CBLAS_TRANSPOSE trans_a, CBLAS_TRANSPOSE trans_b, const CBLAS_INT m,
                            const CBLAS_INT n, const CBLAS_INT k, const float alpha, const float* a,
                            const CBLAS_INT lda, const float* b, const CBLAS_INT ldb, const float beta, float* c,
                            const CBLAS_INT ldc) {
  if (!g_products.timing) return OpenBlasSgemm()(order, trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  const auto start = std::chrono::steady_clock::now();
  OpenBlasSgemm()(order, trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  g_products.seconds += seconds;
  g_products.flops += 2.0 * m * n * k;
  ShapeTally& shape = g_products.by_shape[{trans_a == CblasTrans, trans_b == CblasTrans, m, n, k}];
  shape.seconds += seconds;
  shape.calls += 1;
}

int main(int argc, char** argv) {
  int updates = 300, rounds = 5, batch_size = 128, hidden = higher::AgentConfig{}.hidden;
  std::vector<std::string> encoders = {"flat"};
  std::vector<int> block_counts = {3};
  bool products = false;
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
  app.add_flag("--products", products, "Also time the update's matrix products alone, against a bare 512x512 product");
  CLI11_PARSE(app, argc, argv);
  if (encoders.size() > 1 && block_counts.size() > 1) {
    std::cerr << "bench_learner_update: give several --encoders or several --blocks, not both\n";
    return 2;
  }
  if (products && (encoders.size() > 1 || block_counts.size() > 1)) {
    std::cerr << "bench_learner_update: --products times one case: give one encoder and one block count\n";
    return 2;
  }
  if (products && OpenBlasSgemm() == nullptr) {
    std::cerr << "bench_learner_update: --products finds no cblas_sgemm after this program's: " << dlerror() << "\n";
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
    // A block keeps its colour from a state to the next, as in the world's transitions.
    const int size = higher::ObservationSize(blocks);
    for (int i = 0; i < batch_size; ++i) {
      for (int block = 0; block < blocks; ++block) {
        const size_t colour = static_cast<size_t>(i) * size + block * higher::kFloatsPerBlock + 2;
        std::copy_n(batch.observations.begin() + colour, higher::kNumColors, batch.next_observations.begin() + colour);
      }
    }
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
  if (products) {
    // Rounds of the update with its products timed, beside rounds of the bare product.
    constexpr int kSide = 512;
    std::vector<float> left(kSide * kSide, 0.5f), right(kSide * kSide, 0.25f), result(kSide * kSide);
    std::vector<double> product_s, timed_update_s, peak;
    double flops_per_update = 0;
    for (int round = 0; round <= rounds; ++round) {
      if (round == 1) g_products.by_shape.clear();  // the warm-up's shapes are not counted
      g_products.timing = true;
      g_products.seconds = g_products.flops = 0;
      const auto start = std::chrono::steady_clock::now();
      for (int i = 0; i < updates; ++i) cases[0].learner->Update(cases[0].batch);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / updates;
      g_products.timing = false;
      const auto bare = std::chrono::steady_clock::now();
      for (int i = 0; i < updates; ++i) {
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, kSide, kSide, kSide, 1.0f, left.data(), kSide,
                    right.data(), kSide, 0.0f, result.data(), kSide);
      }
      const double p = std::chrono::duration<double>(std::chrono::steady_clock::now() - bare).count() / updates;
      if (round == 0) continue;  // warm-up
      product_s.push_back(g_products.seconds / updates);
      timed_update_s.push_back(s);
      peak.push_back(2.0 * kSide * kSide * kSide / p);
      flops_per_update = g_products.flops / updates;
    }
    const auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    const double update_s = median(timed_update_s), product = median(product_s), peak_flops = median(peak);
    out["products"] = {{"update_ms_median", 1000 * update_s},
                       {"products_ms_median", 1000 * product},
                       {"rest_ms", 1000 * (update_s - product)},
                       {"product_mflop_per_update", flops_per_update / 1e6},
                       {"peak_gflops", peak_flops / 1e9},
                       {"products_share_of_peak", flops_per_update / product / peak_flops},
                       {"update_share_of_peak", flops_per_update / update_s / peak_flops}};
    // Each shape's time per update, the dearest first, and its own rate against the bare product's.
    std::vector<std::pair<double, nlohmann::json>> shapes;
    const double timed_updates = static_cast<double>(updates) * rounds;
    for (const auto& [shape, tally] : g_products.by_shape) {
      const auto [trans_a, trans_b, m, n, k] = shape;
      const double flops = 2.0 * m * n * k;
      shapes.push_back({tally.seconds, {{"m", m},
                                        {"n", n},
                                        {"k", k},
                                        {"a", trans_a ? "transposed" : "as is"},
                                        {"b", trans_b ? "transposed" : "as is"},
                                        {"calls_per_update", tally.calls / timed_updates},
                                        {"us_per_update", 1e6 * tally.seconds / timed_updates},
                                        {"share_of_peak", flops * tally.calls / tally.seconds / peak_flops}}});
    }
    std::sort(shapes.begin(), shapes.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
    for (auto& shape : shapes) out["products"]["by_shape"].push_back(std::move(shape.second));
  }
  std::cout << out.dump() << "\n";
  return 0;
}
