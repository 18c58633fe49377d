// higher bench memory: the run's memory estimate (EstimateRunBytes, which train checks before it
// starts) against the peak a real run reaches, per relabel source and replay capacity.
#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "agent/train.h"
#include "base/file_util.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/train_options.h"

extern char** environ;

namespace higher {
namespace {

struct BenchMemoryOptions {
  std::string config;
  std::vector<std::string> overrides;
  std::vector<std::string> relabels = {"oracle", "higher"};
  std::vector<int> capacities = {100000, 1000000, 10000000};
  int64_t steps = 100;
  bool json = false;
};

// The peak resident bytes of `higher ARGS` run as a child, and its exit code (ru_maxrss of wait4:
// the whole run, the checkpoint written at its end included).
int64_t PeakOfChild(const std::vector<std::string>& arguments, const std::string& log, int* exit_code) {
  std::vector<char*> argv;
  for (const std::string& argument : arguments) argv.push_back(const_cast<char*>(argument.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = 0;
  const int error = posix_spawn(&pid, "/proc/self/exe", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (error != 0) throw std::runtime_error(std::string("bench memory: cannot start a run: ") + std::strerror(error));
  int status = 0;
  rusage usage{};
  while (wait4(pid, &status, 0, &usage) < 0 && errno == EINTR) {
  }
  *exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return static_cast<int64_t>(usage.ru_maxrss) * 1024;  // kilobytes on Linux
}

int RunBenchMemory(const BenchMemoryOptions& command) {
  namespace fs = std::filesystem;
  nlohmann::json rows = nlohmann::json::array();
  for (const std::string& relabel : command.relabels) {
    for (const int capacity : command.capacities) {
      // The estimate as train makes it for this run.
      std::vector<std::string> overrides = command.overrides;
      overrides.push_back("agent.replay_capacity=" + std::to_string(capacity));
      TrainOptions options = OptionsFromConfig(LoadProjectConfig(command.config, overrides), ParseRelabel(relabel));
      options.steps = command.steps;
      const int64_t estimate = EstimateRunBytes(options);
      // The run, in a scratch folder removed after it.
      std::string scratch = (fs::temp_directory_path() / "higher-bench-memory-XXXXXX").string();
      if (mkdtemp(scratch.data()) == nullptr) throw std::runtime_error("bench memory: cannot create a scratch folder");
      std::vector<std::string> arguments = {"higher", "train", "--relabel", relabel, "--steps", std::to_string(command.steps),
                                            "--out", scratch + "/run"};
      if (!command.config.empty()) arguments.insert(arguments.end(), {"--config", command.config});
      for (const std::string& set : overrides) arguments.insert(arguments.end(), {"--set", set});
      int exit_code = 0;
      const int64_t peak = PeakOfChild(arguments, scratch + "/stderr.txt", &exit_code);
      std::string log;
      ReadFile(scratch + "/stderr.txt", &log);
      std::error_code ignored;
      fs::remove_all(scratch, ignored);
      if (exit_code != 0) {
        // The run's own last line says why (e.g. train's refusal of a run that cannot fit).
        while (!log.empty() && log.back() == '\n') log.pop_back();
        throw std::runtime_error("bench memory: the run with --relabel " + relabel + " and replay_capacity " +
                                 std::to_string(capacity) + " exited with " + std::to_string(exit_code) + ": " +
                                 log.substr(log.rfind('\n') + 1));
      }
      const double mib = 1 << 20;
      rows.push_back({{"relabel", relabel},
                      {"replay_capacity", capacity},
                      {"steps", command.steps},
                      {"estimate_mb", estimate / mib},
                      {"peak_mb", peak / mib},
                      {"estimate_over_peak", static_cast<double>(estimate) / static_cast<double>(peak)}});
      std::cerr << "bench memory: " << relabel << " capacity " << capacity << ": estimate " << estimate / mib
                << " MB, peak " << peak / mib << " MB\n";
    }
  }
  const nlohmann::json out = {{"runs", rows}};
  std::cout << (command.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

}  // namespace

void AddBenchMemoryCommand(CLI::App* bench, int* exit_code) {
  const auto options = std::make_shared<BenchMemoryOptions>();
  CLI::App* command = bench->add_subcommand(
      "memory", "The memory estimate train checks before it starts, against the peak of real runs (one at a time)");
  AddConfig(command, &options->config);
  AddOverrides(command, &options->overrides);
  command->add_option("--relabel", options->relabels, "Relabel sources (comma-separated)")
      ->delimiter(',')
      ->check(CLI::IsMember({"none", "oracle", "higher"}));
  command->add_option("--capacity", options->capacities, "agent.replay_capacity of each run (comma-separated)")
      ->delimiter(',')
      ->check(CLI::Range(2, 1000000000));
  command->add_option("--steps", options->steps, "Environment steps per run")->check(CLI::Range(int64_t{1}, int64_t{100000000}));
  command->add_flag("--json", options->json, "One-line JSON");
  command->callback([=] { *exit_code = RunBenchMemory(*options); });
}

}  // namespace higher
