// Data-parallel training across hosts: each rank in a Linux network namespace of its own, with
// its own interface and address, the hosts joined by a bridge, as docs/distributed.md ("How to run
// across machines") says to run them. Making namespaces needs root (CI runs as root); elsewhere
// these tests skip and say why.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/child_process.h"
#include "tests/run_metrics.h"

namespace {

using higher::ReadText;
using higher::WaitExit;
using higher::WeightChecksums;

// A shell command's exit code; its output goes to `log`.
int Shell(const std::string& command, const std::string& log) {
  return std::system((command + " >> " + log + " 2>&1").c_str());
}

// `count` hosts, 10.231.0.1, .2, ..., each a network namespace with one interface, eth0, whose
// other end is on a bridge in a namespace of its own (the switch). Only loopback and eth0 exist
// in a host. Removed, with their interfaces, when the object goes.
class Hosts {
 public:
  explicit Hosts(int count) : prefix_("higher-test-" + std::to_string(getpid()) + "-"), count_(count) {
    log_ = testing::TempDir() + "/" + prefix_ + "ip.log";
    if (geteuid() != 0) {
      why_not_ = "network namespaces need root (CI runs as root)";
      return;
    }
    const std::string hub = prefix_ + "switch";
    bool made = Shell("ip netns add " + hub, log_) == 0 && Shell("ip -n " + hub + " link add br0 type bridge", log_) == 0 &&
                Shell("ip -n " + hub + " link set br0 up", log_) == 0;
    for (int host = 0; made && host < count; ++host) {
      const std::string name = Namespace(host), port = "h" + std::to_string(host);
      made = Shell("ip netns add " + name, log_) == 0 &&
             Shell("ip link add eth0 netns " + name + " type veth peer name " + port + " netns " + hub, log_) == 0 &&
             Shell("ip -n " + hub + " link set " + port + " master br0 up", log_) == 0 &&
             Shell("ip -n " + name + " addr add " + Address(host) + "/24 dev eth0", log_) == 0 &&
             Shell("ip -n " + name + " link set eth0 up", log_) == 0 && Shell("ip -n " + name + " link set lo up", log_) == 0;
    }
    if (!made) why_not_ = "could not make network namespaces: " + ReadText(log_);
  }
  ~Hosts() {
    // Only a child still running is killed: a reaped one's PID may be another process's now.
    for (const pid_t pid : started_) {
      if (waitpid(pid, nullptr, WNOHANG) == 0) {
        kill(pid, SIGKILL);
        waitpid(pid, nullptr, 0);
      }
    }
    for (int host = 0; host < count_; ++host) Shell("ip netns del " + Namespace(host), log_);
    Shell("ip netns del " + prefix_ + "switch", log_);
  }
  Hosts(const Hosts&) = delete;
  Hosts& operator=(const Hosts&) = delete;

  const std::string& why_not() const { return why_not_; }
  std::string Namespace(int host) const { return prefix_ + std::to_string(host); }
  static std::string Address(int host) { return "10.231.0." + std::to_string(host + 1); }

  // Takes a host's link down (the host vanishes from the network) or up again.
  void SetLink(int host, bool up) { Shell("ip -n " + Namespace(host) + " link set eth0 " + (up ? "up" : "down"), log_); }

  // `higher ARGS` on a host, with GLOO_SOCKET_IFNAME=eth0; stderr into `errors`, stdout dropped.
  pid_t Start(int host, const std::vector<std::string>& arguments, const std::string& errors) {
    std::vector<std::string> args = {"ip", "netns", "exec", Namespace(host), "env", "GLOO_SOCKET_IFNAME=eth0", HIGHER_BINARY};
    args.insert(args.end(), arguments.begin(), arguments.end());
    const pid_t pid = higher::StartChild(args, errors, /*search_path=*/true);
    EXPECT_GT(pid, 0) << "cannot start ip netns exec";
    started_.push_back(pid);
    return pid;
  }

 private:
  std::string prefix_, log_, why_not_;
  int count_;
  std::vector<pid_t> started_;
};

// A short oracle run's options, the same on every rank (ranks check that they agree).
std::vector<std::string> RunOptions(int rank, int ranks, int64_t steps, const std::string& out, bool resume,
                                    int rank_timeout_s) {
  std::vector<std::string> options = {"train", "--rank", std::to_string(rank), "--world-size", std::to_string(ranks),
                                      "--master", Hosts::Address(0) + ":29500", "--rank-timeout", std::to_string(rank_timeout_s),
                                      "--steps", std::to_string(steps), "--seed", "3", "--relabel", "oracle",
                                      "--set", "env.num_blocks=2", "--set", "agent.eval_every=1000",
                                      "--set", "agent.eval_episodes=16", "--set", "agent.num_envs=4",
                                      "--set", "agent.learning_starts=200", "--out", out};
  if (resume) options.push_back("--resume");
  return options;
}

// Every rank of a run, each on its host; true when all exit 0. Rank 0 writes `out`; the others
// are given a folder of their own, which they must leave unwritten.
bool TrainOnHosts(Hosts* hosts, int ranks, int64_t steps, const std::string& out, bool resume, int rank_timeout_s,
                  std::string* errors) {
  std::vector<pid_t> pids;
  for (int rank = 0; rank < ranks; ++rank) {
    const std::string rank_out = rank == 0 ? out : out + "_rank" + std::to_string(rank);
    pids.push_back(hosts->Start(rank, RunOptions(rank, ranks, steps, rank_out, resume, rank_timeout_s), out + ".rank" + std::to_string(rank) + ".stderr"));
  }
  bool all_done = true;
  for (int rank = 0; rank < ranks; ++rank) {
    const int code = WaitExit(pids[static_cast<size_t>(rank)]);
    all_done = all_done && code == 0;
    *errors += "rank " + std::to_string(rank) + " exited " + std::to_string(code) + ": " +
               ReadText(out + ".rank" + std::to_string(rank) + ".stderr") + "\n";
  }
  return all_done;
}

// Three ranks on three hosts, the master on the first, train one run: their weights are the same
// bits, only rank 0 writes, and a run stopped halfway and resumed on the hosts is the same run.
TEST(MultiHost, ThreeHostsTrainOneRunThatResumesExactly) {
  Hosts hosts(3);
  if (!hosts.why_not().empty()) GTEST_SKIP() << hosts.why_not();
  const std::string straight = testing::TempDir() + "/multi_host_straight", halves = testing::TempDir() + "/multi_host_halves";
  for (const std::string& run : {straight, halves}) {
    for (const char* suffix : {"", "_rank1", "_rank2"}) std::filesystem::remove_all(run + suffix);
  }
  std::string errors;
  ASSERT_TRUE(TrainOnHosts(&hosts, 3, 2000, straight, false, 30, &errors)) << errors;
  const std::vector<std::string> checksums = WeightChecksums(straight);
  ASSERT_EQ(checksums.size(), 3u);
  EXPECT_EQ(checksums[0], checksums[1]);
  EXPECT_EQ(checksums[0], checksums[2]);
  EXPECT_FALSE(std::filesystem::exists(straight + "_rank1"));
  EXPECT_FALSE(std::filesystem::exists(straight + "_rank2"));

  ASSERT_TRUE(TrainOnHosts(&hosts, 3, 1000, halves, false, 30, &errors)) << errors;
  ASSERT_TRUE(TrainOnHosts(&hosts, 3, 2000, halves, true, 30, &errors)) << errors;
  const std::vector<std::string> metrics = higher::MetricsWithoutWallTime(straight);
  ASSERT_EQ(metrics.size(), 2u);
  EXPECT_EQ(higher::MetricsWithoutWallTime(halves), metrics);
}

// A host whose link goes down mid-run (its process lives on) is named, rank and address, by the
// other within --rank-timeout, in one line; the checkpoint before it stays whole, and with the
// link back up both ranks resume the run to its end.
TEST(MultiHost, AHostWhoseLinkGoesDownIsNamedWithinTheTimeout) {
  Hosts hosts(2);
  if (!hosts.why_not().empty()) GTEST_SKIP() << hosts.why_not();
  const std::string run = testing::TempDir() + "/multi_host_vanish";
  std::filesystem::remove_all(run);
  std::filesystem::remove_all(run + "_rank1");
  const std::string errors0 = run + ".rank0.stderr", errors1 = run + ".rank1.stderr";
  const pid_t rank0 = hosts.Start(0, RunOptions(0, 2, 1000000, run, false, 5), errors0);
  const pid_t rank1 = hosts.Start(1, RunOptions(1, 2, 1000000, run + "_rank1", false, 5), errors1);
  for (int i = 0; i < 600 && !std::filesystem::exists(run + "/checkpoint.bin"); ++i) usleep(100000);
  ASSERT_TRUE(std::filesystem::exists(run + "/checkpoint.bin")) << ReadText(errors0);

  const auto cut = std::chrono::steady_clock::now();
  hosts.SetLink(1, false);
  EXPECT_EQ(WaitExit(rank0), 1);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - cut).count();
  EXPECT_LT(seconds, 5 + 3) << "--rank-timeout is 5 s";
  RecordProperty("seconds_to_stop", std::to_string(seconds));  // in --gtest_output=json
  std::string error = ReadText(errors0);
  error = error.substr(error.rfind('\n', error.size() - 2) + 1);
  EXPECT_NE(error.find("higher: error: rank 0: "), std::string::npos) << error;
  EXPECT_NE(error.find("failed: rank 1 at [" + Hosts::Address(1) + "] ended"), std::string::npos) << error;
  EXPECT_NE(error.find("ended or the network broke (no answer within 5 s"), std::string::npos) << error;
  EXPECT_NE(WaitExit(rank1), 0);  // it cannot reach rank 0 either

  // The checkpoint is the last whole one; from it, with the link back, the run ends as asked.
  const std::string checkpoint = ReadText(run + "/checkpoint.bin");
  const size_t at = checkpoint.find("\"env_steps\":");
  ASSERT_NE(at, std::string::npos);
  const int64_t steps = std::stoll(checkpoint.substr(at + 12));
  hosts.SetLink(1, true);
  std::string errors;
  ASSERT_TRUE(TrainOnHosts(&hosts, 2, steps + 1000, run, true, 30, &errors)) << errors;
  const std::vector<std::string> metrics = higher::MetricsWithoutWallTime(run);
  ASSERT_FALSE(metrics.empty());
  EXPECT_EQ(nlohmann::json::parse(metrics.back())["env_steps"], steps + 1000);
}

}  // namespace
