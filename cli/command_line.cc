#include "cli/command_line.h"

#include <unistd.h>

#include <cerrno>

#include "base/text_util.h"  // ParseSeed, Quoted
#include "envs/goal.h"        // kMaxBlocks

namespace higher {

namespace {
std::vector<std::string>& Arguments() {
  static std::vector<std::string> arguments;
  return arguments;
}
}  // namespace

void RememberArguments(int argc, char** argv) { Arguments().assign(argv, argv + argc); }
const std::vector<std::string>& RememberedArguments() { return Arguments(); }

void WriteStderrLine(const std::string& line) {
  const std::string text = line + "\n";
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(STDERR_FILENO, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;  // stderr is gone: nothing else can report it
    written += static_cast<size_t>(n);
  }
}

void AddConfig(CLI::App* command, std::string* path) {
  command->add_option("--config", *path, "Config JSON (default: built-in defaults, as configs/default.json)")
      ->check(CLI::ExistingFile);
}

void AddOverrides(CLI::App* command, std::vector<std::string>* overrides) {
  command->add_option("--set", *overrides, "Override a config value: section.key=value (repeatable)");
}

const CLI::Validator& SeedText() {
  static const CLI::Validator validator(
      [](std::string& text) {
        uint64_t seed = 0;
        return ParseSeed(text, &seed) ? std::string()
                                      : "expected a whole number from 0 to 2^64 - 1, got " + Quoted(text);
      },
      "SEED");
  return validator;
}

CLI::Option* AddSeed(CLI::App* command, uint64_t* seed, const std::string& description) {
  return command->add_option("--seed", *seed, description)->check(SeedText());
}

CLI::Option* AddBlocks(CLI::App* command, int* blocks, const std::string& description) {
  static const CLI::Validator validator(
      [](std::string& text) {
        const bool count = text.size() == 1 && text[0] >= '2' && text[0] <= '0' + kMaxBlocks;
        return count ? std::string()
                     : "expected a block count from 2 to " + std::to_string(kMaxBlocks) + ", got " + Quoted(text);
      },
      "N");
  return command->add_option("--blocks", *blocks, description)->check(validator);
}

}  // namespace higher
