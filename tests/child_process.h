// What the tests that drive `higher` as child processes share: starting one with its stderr in a
// file, waiting for it, reading what it wrote.
#pragma once

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern char** environ;

namespace higher {

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// `args` (args[0] the program: a path, or with search_path a name looked up in PATH) as a child
// process, stdout dropped and stderr into `errors`; -1 if it cannot start.
inline pid_t StartChild(std::vector<std::string> args, const std::string& errors, bool search_path = false) {
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, errors.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  const int failed = search_path ? posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ)
                                 : posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  return failed == 0 ? pid : -1;
}

// A child's exit code; 128 + the signal that killed it.
inline int WaitExit(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// Each rank's checksum of its weights, as rank 0's checkpoint holds them (its meta, then one in
// each other rank's section).
inline std::vector<std::string> WeightChecksums(const std::string& run) {
  const std::string checkpoint = ReadText(run + "/checkpoint.bin");
  const std::string key = "\"weights_checksum\":";
  std::vector<std::string> checksums;
  for (size_t at = checkpoint.find(key); at != std::string::npos; at = checkpoint.find(key, at + 1)) {
    checksums.push_back(checkpoint.substr(at + key.size(), checkpoint.find_first_of(",}", at) - at - key.size()));
  }
  return checksums;
}

}  // namespace higher
