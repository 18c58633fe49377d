#include "agent/distributed.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <exception>
#include <functional>
#include <thread>
#include <vector>

#include "agent/checkpoint.h"
#include "agent/training_run.h"
#include "tests/agent/quick_train.h"

namespace higher {
namespace {

// Runs body(rank) for ranks 0..world-1 at once, one thread each, and rethrows the first error.
void OnRanks(int world, const std::function<void(int)>& body) {
  std::vector<std::exception_ptr> errors(world);
  std::vector<std::thread> threads;
  for (int rank = 0; rank < world; ++rank) {
    threads.emplace_back([&, rank] {
      try {
        body(rank);
      } catch (...) {
        errors[rank] = std::current_exception();
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const std::exception_ptr& error : errors) {
    if (error) std::rethrow_exception(error);
  }
}

RankOptions Loopback(int rank, int world, int port, double timeout_s = 20) {
  RankOptions options;
  options.rank = rank;
  options.world_size = world;
  options.master_port = port;
  options.timeout_s = timeout_s;
  return options;
}

TEST(RankGroup, SumsAndSendsBetweenTwoRanks) {
  const int port = FreeLoopbackPort();
  std::vector<std::vector<float>> sums(2);
  std::string received, empty = "not yet";
  OnRanks(2, [&](int rank) {
    RankGroup group(Loopback(rank, 2, port));
    EXPECT_EQ(group.rank(), rank);
    std::vector<float> values(1000);
    for (int i = 0; i < 1000; ++i) values[i] = 0.1f * i + rank;
    group.Sum(values.data(), static_cast<int64_t>(values.size()));
    sums[rank] = values;
    if (rank == 1) group.Send(std::string(1 << 20, 'x') + "end", 0);
    if (rank == 0) received = group.Receive(1);
    if (rank == 0) group.Send("", 1);
    if (rank == 1) empty = group.Receive(0);
  });
  EXPECT_EQ(sums[0], sums[1]);  // the same bits on every rank
  EXPECT_FLOAT_EQ(sums[0][10], 2 * 1.0f + 1);
  EXPECT_EQ(received.size(), (1u << 20) + 3);
  EXPECT_EQ(received.substr(received.size() - 3), "end");
  EXPECT_EQ(empty, "");
}

// From three ranks on, float addition's order matters (1e8 + 1 is 1e8): every rank must still get
// the same bits, or their networks drift apart (a plain ring adds in another order on each rank).
TEST(RankGroup, ThreeRanksGetTheSameBitsOfASum) {
  const int port = FreeLoopbackPort();
  std::vector<std::vector<float>> sums(3);
  OnRanks(3, [&](int rank) {
    RankGroup group(Loopback(rank, 3, port));
    const float big[3] = {1e8f, 1.0f, -1e8f};
    std::vector<float> values(5000);
    for (int i = 0; i < 5000; ++i) values[i] = big[(rank + i) % 3] + 0.25f * static_cast<float>(i % 7);
    group.Sum(values.data(), static_cast<int64_t>(values.size()));
    sums[rank] = values;
  });
  EXPECT_TRUE(sums[0] == sums[1]) << "ranks 0 and 1 got different sums";
  EXPECT_TRUE(sums[0] == sums[2]) << "ranks 0 and 2 got different sums";
}

// Bad launches are refused before training, within the timeout, by name.
TEST(RankGroup, AnUnreachableMasterOrABusyPortIsNamed) {
  const int port = FreeLoopbackPort();
  const auto start = std::chrono::steady_clock::now();
  try {
    RankGroup group(Loopback(1, 2, port, /*timeout_s=*/2));
    FAIL() << "joined a group with no master";
  } catch (const RankError& e) {
    EXPECT_NE(std::string(e.what()).find("rank 1 cannot reach the master at 127.0.0.1:" + std::to_string(port)),
              std::string::npos) << e.what();
  }
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(15));

  // A port another process listens on.
  const int busy = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = htons(static_cast<uint16_t>(port));
  ASSERT_EQ(bind(busy, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
  ASSERT_EQ(listen(busy, 1), 0);
  try {
    RankGroup group(Loopback(0, 2, port, /*timeout_s=*/2));
    FAIL() << "served on a busy port";
  } catch (const RankError& e) {
    EXPECT_NE(std::string(e.what()).find("rank 0 cannot serve the rendezvous on 127.0.0.1:" + std::to_string(port)),
              std::string::npos) << e.what();
  }
  close(busy);

  std::string host;
  int parsed = 0;
  EXPECT_TRUE(ParseMasterAddress("10.0.0.2:29500", &host, &parsed));
  EXPECT_EQ(host, "10.0.0.2");
  EXPECT_EQ(parsed, 29500);
  for (const char* bad : {"10.0.0.2", ":29500", "host:", "host:0", "host:65536", "host:29x"}) {
    EXPECT_FALSE(ParseMasterAddress(bad, &host, &parsed)) << bad;
  }
}

// A quick run on `world` ranks in this process; each rank's options and run, for the checks.
struct RankRuns {
  std::vector<TrainOptions> options;
  std::vector<std::vector<float>> networks;  // each rank's online and target weights
  std::vector<int64_t> updates;
};

RankRuns TrainOnRanks(const TrainOptions& base, int world, const std::function<void(TrainOptions*)>& adjust = nullptr) {
  const int port = FreeLoopbackPort();
  RankRuns runs;
  runs.options.assign(world, base);
  runs.networks.resize(world);
  runs.updates.resize(world);
  OnRanks(world, [&](int rank) {
    RankGroup group(Loopback(rank, world, port));
    TrainOptions& options = runs.options[rank];
    options.ranks = &group;
    if (adjust) adjust(&options);
    TrainingRun run(options);
    run.Run();
    runs.networks[rank] = run.learner().Weights();
    runs.updates[rank] = run.updates();
  });
  return runs;
}

TrainOptions TwoRankOptions(const std::string& name) {
  TrainOptions options = QuickOptions(FreshRunDirectory("distributed_" + name));
  options.agent.actor_thread = false;
  options.agent.eval_every = 2000;
  options.agent.eval_episodes = 40;
  options.steps = 4000;
  return options;
}

// The ranks average their gradients every update, so their networks (and Adam's moments) stay
// bitwise the same; rank 0 alone writes the run, its checkpoint holding rank 1's state.
TEST(DistributedTraining, TwoRanksKeepIdenticalNetworksAndRankZeroWritesTheRun) {
  const RankRuns runs = TrainOnRanks(TwoRankOptions("identical"), 2);
  EXPECT_GT(runs.updates[0], 500);
  EXPECT_EQ(runs.updates[0], runs.updates[1]);
  EXPECT_TRUE(runs.networks[0] == runs.networks[1]) << "the ranks' networks differ";
  const std::string out = runs.options[0].out;
  const std::vector<nlohmann::json> metrics = ReadMetricsLines(out);
  ASSERT_EQ(metrics.size(), 2u);
  EXPECT_EQ(metrics[1]["env_steps"], 4000);  // over both ranks
  EXPECT_EQ(metrics[1]["updates"], runs.updates[0]);
  const auto sections = ReadCheckpoint(out + "/checkpoint.bin");
  EXPECT_EQ(sections.count("rank1"), 1u);
  EXPECT_EQ(nlohmann::json::parse(sections.at("meta"))["world_size"], 2);
}

// Two ranks with batch B take the mean gradient of 2B rows an update: near one process with
// batch 2B making as many updates on as much experience (updates_per_step halved). Tolerances
// (docs/distributed.md): success within 0.25 and mean Q within 0.1 at 4000 env steps.
TEST(DistributedTraining, TwoRanksMatchOneProcessWithTwiceTheBatch) {
  const RankRuns runs = TrainOnRanks(TwoRankOptions("vs_single"), 2);
  TrainOptions single = TwoRankOptions("single_2b");
  single.agent.batch_size *= 2;
  single.agent.updates_per_step /= 2;
  TrainingRun run(single);
  run.Run();
  EXPECT_NEAR(static_cast<double>(run.updates()), static_cast<double>(runs.updates[0]), 0.02 * run.updates());
  const nlohmann::json two = ReadMetricsLines(runs.options[0].out).back(), one = ReadMetricsLines(single.out).back();
  EXPECT_NEAR(two["success_train"].get<double>(), one["success_train"].get<double>(), 0.25) << two.dump() << "\n" << one.dump();
  EXPECT_NEAR(two["mean_q"].get<double>(), one["mean_q"].get<double>(), 0.1) << two.dump() << "\n" << one.dump();
}

// Stopped at 2000 env steps and resumed on two ranks to 4000: the run two ranks make straight.
// Resuming on another number of ranks is refused by name.
TEST(DistributedTraining, AResumedGroupIsTheUninterruptedGroup) {
  const RankRuns straight = TrainOnRanks(TwoRankOptions("straight"), 2);
  TrainOptions options = TwoRankOptions("resumed");
  options.steps = 2000;
  TrainOnRanks(options, 2);
  options.steps = 4000;
  options.resume = true;
  const RankRuns resumed = TrainOnRanks(options, 2);
  EXPECT_EQ(MetricsWithoutWallTime(options.out), MetricsWithoutWallTime(straight.options[0].out));
  EXPECT_TRUE(resumed.networks[0] == straight.networks[0]);

  options.steps = 6000;
  try {
    Train(options);
    FAIL() << "a two-rank run resumed on one process";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("was trained on 2 ranks; resume it with --workers 2"), std::string::npos) << e.what();
  }
}

// Ranks started with different configs stop before training, each saying which key differs.
TEST(DistributedTraining, RanksStartedDifferentlyAreRefusedByKey) {
  const TrainOptions options = TwoRankOptions("mismatch");
  try {
    TrainOnRanks(options, 2, [&](TrainOptions* rank_options) {
      if (rank_options->ranks->rank() == 1) rank_options->agent.gamma = 0.7;
    });
    FAIL() << "trained with different configs";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("rank 1 was started differently from rank 0: agent.gamma is 0.7 there"),
              std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(options.out + "/metrics.jsonl"));
  EXPECT_FALSE(std::filesystem::exists(options.out + "/config.json"));
}

}  // namespace
}  // namespace higher
