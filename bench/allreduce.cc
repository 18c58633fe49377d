// The gradient allreduce of data-parallel training, timed (prints JSON lines): RankGroup::Sum on
// processes of this machine meeting over loopback, against message size and number of ranks
// (docs/distributed.md). The last line gives the default Q-network's gradient size.
//   ./build/bench_allreduce --ranks 2,3,4 --floats 1000,10000,100000,1000000 --rounds 50
// Or one rank of a group across hosts, each host starting its own, as `train` does:
//   ./build/bench_allreduce --rank R --world-size N --master HOST:PORT --floats ...
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "agent/distributed.h"
#include "agent/learner.h"
#include "envs/block_world.h"
#include "envs/goal.h"

namespace {

// One rank: a warm-up, then each size summed `rounds` times; rank 0 prints the medians.
void TimeRank(const higher::RankOptions& options, const std::vector<int64_t>& sizes, int rounds) {
  higher::RankGroup group(options);
  for (const int64_t floats : sizes) {
    std::vector<float> values(static_cast<size_t>(floats), 1.0f);
    std::vector<double> ms;
    for (int round = -5; round < rounds; ++round) {
      const auto start = std::chrono::steady_clock::now();
      group.Sum(values.data(), floats);
      const double elapsed = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
      if (round >= 0) ms.push_back(elapsed);
    }
    std::sort(ms.begin(), ms.end());
    if (options.rank == 0) {
      std::printf("%s\n", nlohmann::json{{"ranks", options.world_size},
                                         {"floats", floats},
                                         {"bytes", floats * 4},
                                         {"median_ms", ms[ms.size() / 2]},
                                         {"p90_ms", ms[ms.size() * 9 / 10]}}
                              .dump()
                              .c_str());
      std::fflush(stdout);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> ranks = {2, 3, 4};
  std::vector<int64_t> sizes = {1000, 10000, 100000, 1000000};
  int rounds = 50;
  CLI::App app{"Gloo allreduce time on loopback processes (prints JSON lines)"};
  app.add_option("--ranks", ranks, "Numbers of ranks (comma-separated)")->delimiter(',')->check(CLI::Range(2, 16));
  app.add_option("--floats", sizes, "Message sizes in floats (comma-separated)")->delimiter(',')->check(CLI::Range(1, 100000000));
  app.add_option("--rounds", rounds, "Timed sums per size (the median is printed)")->check(CLI::Range(1, 100000));
  int rank = -1, world_size = 0;
  std::string master;
  app.add_option("--rank", rank, "This process's rank of a group across hosts (with --world-size and --master)")
      ->check(CLI::Range(0, 1023));
  app.add_option("--world-size", world_size, "Ranks of the group across hosts")->check(CLI::Range(2, 1024));
  app.add_option("--master", master, "HOST:PORT of rank 0's rendezvous");
  CLI11_PARSE(app, argc, argv);

  // One rank of a group across hosts: the same sums, over the network GLOO_SOCKET_IFNAME names.
  if (rank >= 0) {
    higher::RankOptions options;
    options.rank = rank;
    options.world_size = world_size;
    if (world_size < 2 || rank >= world_size || !higher::ParseMasterAddress(master, &options.master_host, &options.master_port)) {
      std::fprintf(stderr, "bench_allreduce: --rank needs --world-size above it and --master HOST:PORT\n");
      return 2;
    }
    higher::UseOneComputeThread();
    try {
      TimeRank(options, sizes, rounds);
    } catch (const higher::RankError& e) {
      std::fprintf(stderr, "bench_allreduce: %s\n", e.what());
      return 1;
    }
    return 0;
  }

  // Each world: that many processes of this one, forked before any torch thread exists.
  for (const int world : ranks) {
    const int port = higher::FreeLoopbackPort();
    std::vector<pid_t> children;
    for (int rank = 0; rank < world; ++rank) {
      const pid_t pid = fork();
      if (pid == 0) {
        higher::UseOneComputeThread();
        higher::RankOptions options;
        options.rank = rank;
        options.world_size = world;
        options.master_port = port;
        TimeRank(options, sizes, rounds);
        _exit(0);
      }
      children.push_back(pid);
    }
    for (const pid_t pid : children) waitpid(pid, nullptr, 0);
  }

  // The default network's gradient: what each update sums.
  higher::AgentConfig config;
  constexpr int kBlocks = 3, kTokens = 24, kVocab = 128;
  const higher::Learner learner(config, higher::ObservationSize(kBlocks), kBlocks * higher::kNumDirections, kVocab, kTokens, 0,
                                {4, 5, 6, 7, 8});
  std::printf("%s\n", nlohmann::json{{"default_network_floats", learner.Weights().size() / 2}}.dump().c_str());
  return 0;
}
