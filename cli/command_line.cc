#include "cli/command_line.h"

#include "base/text_util.h"  // ParseSeed, Quoted

namespace higher {

namespace {
std::vector<std::string>& Arguments() {
  static std::vector<std::string> arguments;
  return arguments;
}
}  // namespace

void RememberArguments(int argc, char** argv) { Arguments().assign(argv, argv + argc); }
const std::vector<std::string>& RememberedArguments() { return Arguments(); }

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

}  // namespace higher
