// The HER acceptance benchmark stable-baselines3 uses for its own HER (agent/bit_flip_her.h):
// prints JSON per seed, the training success of the last 50 episodes and the greedy success on
// 100 fresh episodes, with and without relabelling.
//   ./build/bench_her_bit_flip --seeds 3
//   ./build/bench_her_bit_flip --steps 1500 --lr 2e-3 --target-every 100 --seeds 3
#include <CLI/CLI.hpp>

#include <iostream>

#include "agent/bit_flip_her.h"
#include "agent/learner.h"

int main(int argc, char** argv) {
  higher::BitFlipHerOptions options;
  CLI::App app{"HER acceptance benchmark on bit flipping (prints JSON)"};
  app.add_option("--bits", options.bits, "Bits")->check(CLI::Range(2, 40));
  app.add_option("--steps", options.steps, "Env steps")->check(CLI::Range(200, 10000000));
  app.add_option("--lr", options.learning_rate, "Adam learning rate");
  app.add_option("--target-every", options.target_every, "Hard target copy period (updates)");
  app.add_option("--gamma", options.gamma, "Discount");
  app.add_option("--hidden", options.hidden, "State layer width");
  app.add_flag("--gru-encoder", options.gru_encoder, "GRU goal encoder instead of the flat one");
  bool no_film = false, no_dueling = false, no_double = false;
  app.add_flag("--no-film", no_film, "No FiLM: the goal code only beside the state");
  app.add_flag("--no-dueling", no_dueling, "Plain Q head");
  app.add_flag("--no-double", no_double, "Plain DQN targets");
  int seeds = 1;
  app.add_option("--seed", options.seed, "First seed");
  app.add_option("--seeds", seeds, "Seeds to run (seed, seed + 1, ...)")->check(CLI::Range(1, 100));
  CLI11_PARSE(app, argc, argv);
  options.film = !no_film;
  options.dueling = !no_dueling;
  options.double_dqn = !no_double;
  higher::UseOneComputeThread();

  // Each seed with and without relabelling.
  std::cout << "{\"bits\": " << options.bits << ", \"steps\": " << options.steps << ", \"hidden\": " << options.hidden
            << ", \"runs\": [";
  for (int s = 0; s < seeds; ++s) {
    higher::BitFlipHerOptions run = options;
    run.seed = options.seed + s;
    run.relabel = true;
    const higher::BitFlipHerResult with = higher::TrainBitFlipHer(run);
    run.relabel = false;
    const higher::BitFlipHerResult without = higher::TrainBitFlipHer(run);
    std::cout << (s > 0 ? ", " : "") << "{\"seed\": " << run.seed << ", \"her\": {\"training_success_last50\": "
              << with.training_success << ", \"greedy_success\": " << with.greedy_success
              << "}, \"no_relabel\": {\"training_success_last50\": " << without.training_success
              << ", \"greedy_success\": " << without.greedy_success << "}}";
  }
  std::cout << "]}\n";
  return 0;
}
