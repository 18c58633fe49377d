// train --workers N: N ranks of the same command on this machine, meeting over loopback.
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "agent/distributed.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "base/text_util.h"

namespace higher {
namespace {

// The ranks' processes, for the signal handler to pass a stop on to.
std::vector<pid_t> g_ranks;
volatile sig_atomic_t g_stopping = 0;  // a stop asked for: no restart after it
extern "C" void ForwardStop(int signal) {
  g_stopping = 1;
  for (const pid_t pid : g_ranks) kill(pid, signal);
}

// This command line without --workers and --max-restarts, as rank `rank` of `world` meeting at
// the port (and resuming, for a restart). Each rank runs on one thread: N processes already use
// N cores.
std::vector<std::string> RankArguments(int rank, int world, int port, bool resume) {
  std::vector<std::string> arguments;
  const std::vector<std::string>& own = RememberedArguments();
  bool resumes = false;
  for (size_t i = 0; i < own.size(); ++i) {
    if (own[i] == "--workers" || own[i] == "--max-restarts") {
      ++i;
      continue;
    }
    if (own[i].rfind("--workers=", 0) == 0 || own[i].rfind("--max-restarts=", 0) == 0) continue;
    resumes = resumes || own[i] == "--resume";
    arguments.push_back(own[i]);
  }
  if (resume && !resumes) arguments.push_back("--resume");
  for (const std::string& extra : {std::string("--rank"), std::to_string(rank), std::string("--world-size"),
                                   std::to_string(world), std::string("--master"), "127.0.0.1:" + std::to_string(port),
                                   std::string("--set"), std::string("agent.actor_thread=false")}) {
    arguments.push_back(extra);
  }
  return arguments;
}

// How a rank's process ended, in words; "" for exit code 0.
std::string Ending(int status) {
  if (WIFSIGNALED(status)) return std::string("was killed by signal ") + std::to_string(WTERMSIG(status)) + " (" +
                                 strsignal(WTERMSIG(status)) + ")";
  if (WIFEXITED(status) && WEXITSTATUS(status) != 0) return "ended with exit code " + std::to_string(WEXITSTATUS(status));
  return "";
}

// Starts the ranks: copies of this executable meeting at a fresh loopback port; only rank 0
// writes to stdout.
void StartRanks(int world, bool resume) {
  const int port = FreeLoopbackPort();
  WriteStderrLine("train: " + std::to_string(world) + " workers, meeting at 127.0.0.1:" + std::to_string(port));
  const pid_t launcher = getpid();
  g_ranks.clear();
  g_ranks.reserve(static_cast<size_t>(world));  // the signal handler reads it: no reallocation under it
  for (int rank = 0; rank < world; ++rank) {
    std::vector<std::string> arguments = RankArguments(rank, world, port, resume);
    const pid_t pid = fork();
    if (pid < 0) throw std::runtime_error(std::string("train --workers: cannot start a process: ") + std::strerror(errno));
    if (pid == 0) {
      // A rank dies with its launcher: killed (even by SIGKILL), it sends the ranks SIGTERM,
      // so they checkpoint, stop and free the run's lock (#37: they trained on as orphans). The
      // launcher may have gone before this line: then the rank stops at once.
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != launcher) _exit(1);
      std::vector<char*> argv;
      for (std::string& argument : arguments) argv.push_back(argument.data());
      argv.push_back(nullptr);
      execv("/proc/self/exe", argv.data());
      WriteStderrLine("train --workers: cannot run " + arguments[0] + ": " + std::strerror(errno));
      _exit(127);
    }
    g_ranks.push_back(pid);
    WriteStderrLine("train: rank " + std::to_string(rank) + " is PID " + std::to_string(pid));
  }
}

// How the group ended: the first failed rank's exit code (0: all done; 130: stopped) and, for a
// failure, what happened to which rank.
struct GroupEnding {
  int exit_code = 0;
  std::string cause;
  bool run_finished = false;  // rank 0 ended with 0: the run reached its steps and checkpointed them
};

// Waits for all ranks. The first to fail is named; the others then fail on their own within
// --rank-timeout (their peer is gone), and are killed if they outlast it.
GroupEnding WaitForRanks(double rank_timeout_s) {
  using Clock = std::chrono::steady_clock;
  const int world = static_cast<int>(g_ranks.size());
  Clock::time_point deadline = Clock::time_point::max();
  std::vector<bool> ended(world, false);
  GroupEnding ending;
  int running = world;
  while (running > 0) {
    int status = 0;
    const pid_t pid = waitpid(-1, &status, WNOHANG);
    if (pid == 0 || (pid < 0 && errno == EINTR)) {
      if (Clock::now() > deadline) {
        for (int rank = 0; rank < world; ++rank) {
          if (!ended[rank]) kill(g_ranks[rank], SIGKILL);
        }
      }
      usleep(20000);
      continue;
    }
    if (pid < 0) break;
    int rank = 0;
    while (rank < world && g_ranks[rank] != pid) ++rank;
    if (rank == world) continue;
    ended[rank] = true;
    --running;
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 1;
    if (rank == 0 && WIFEXITED(status) && code == 0) ending.run_finished = true;
    if (ending.exit_code != 0 || code == 0) continue;
    ending.exit_code = code;
    if (code == 130) continue;  // a stop, which every rank checkpointed: no failure
    ending.cause = "rank " + std::to_string(rank) + " (PID " + std::to_string(pid) + ") " + Ending(status);
    WriteStderrLine("train --workers: " + ending.cause);
    deadline = Clock::now() + std::chrono::milliseconds(static_cast<int64_t>(rank_timeout_s * 1000) + 5000);
  }
  return ending;
}

}  // namespace

std::string RestartCause(int restart, int max_restarts, const std::string& what) {
  return "restart " + std::to_string(restart) + " of " + std::to_string(max_restarts) + " after " + what;
}

int RunWorkers(const TrainCommandOptions& command) {
  setenv(kLaunchCommandVariable, ShellCommand(RememberedArguments()).c_str(), 1);
  signal(SIGINT, ForwardStop);
  signal(SIGTERM, ForwardStop);
  // The group, and after a rank's failure the group again from the last checkpoint, up to
  // --max-restarts times (what torchrun's elastic agent does). A stop is not a failure.
  GroupEnding ending;
  for (int restart = 0;; ++restart) {
    StartRanks(command.workers, restart > 0);
    ending = WaitForRanks(command.rank_timeout);
    // Exit code 2 is input the program refused: the same again would be refused again.
    if (ending.exit_code == 0 || ending.exit_code == 2 || ending.exit_code == 130 || g_stopping ||
        restart == command.max_restarts) {
      break;
    }
    if (ending.run_finished) {
      WriteStderrLine("train --workers: no restart: rank 0 finished the run and its last checkpoint");
      break;
    }
    if (!std::filesystem::exists(command.out + "/checkpoint.bin")) {
      WriteStderrLine("train --workers: no restart: " + command.out + " has no checkpoint yet to restart from");
      break;
    }
    const std::string cause = RestartCause(restart + 1, command.max_restarts, ending.cause);
    WriteStderrLine("train --workers: " + cause + "; from the last checkpoint");
    setenv(kRestartCauseVariable, cause.c_str(), 1);
  }
  signal(SIGINT, SIG_DFL);
  signal(SIGTERM, SIG_DFL);
  g_ranks.clear();
  return ending.exit_code;
}

}  // namespace higher
