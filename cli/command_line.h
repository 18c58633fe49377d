// The command line: each cli/*_commands.cc registers its own subcommands with CLI11, using the
// options every command shares (--config, --set, --seed).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace higher {

// --config FILE, for every command that reads the world.
void AddConfig(CLI::App* command, std::string* path);
// --set section.key=value, repeatable: config values on top of --config.
void AddOverrides(CLI::App* command, std::vector<std::string>* overrides);
// Seeds as written: a whole number from 0 to 2^64 - 1 (CLI11 alone read "-1" as 2^64 - 1 and
// clamped "1e23").
const CLI::Validator& SeedText();
// A --seed option: every command's seed goes through SeedText.
CLI::Option* AddSeed(CLI::App* command, uint64_t* seed, const std::string& description);

// --blocks N, for the commands that make a world: its block count, 2 to kMaxBlocks (checked as
// written, so "5-2" or "9" is refused by name). *blocks stays 0 when the option is not given.
CLI::Option* AddBlocks(CLI::App* command, int* blocks, const std::string& description);
// Its description for the commands that read the world from --config.
inline constexpr char kBlocksHelp[] = "Blocks in the scene, 2 to 5 (default: the config's env.num_blocks)";

// The process's own arguments, as main got them (train --workers starts copies of itself).
void RememberArguments(int argc, char** argv);
const std::vector<std::string>& RememberedArguments();

// Writes `line` and a newline to stderr in one write(2): the ranks of train --workers and their
// launcher share stderr, and a message written piecewise interleaves with another process's.
void WriteStderrLine(const std::string& line);

// The subcommands of each command file, in the order `higher --help` lists them. Each stores its
// options with its callbacks, which set *exit_code to the command's.
void AddWorldCommands(CLI::App* app, int* exit_code);      // scene, render, oracle
void AddBenchCommands(CLI::App* app, int* exit_code);      // bench random, env, all, learn, compare
void AddBenchMemoryCommand(CLI::App* bench, int* exit_code);  // bench memory (called by AddBenchCommands)
void AddDataCommands(CLI::App* app, int* exit_code);       // tokenizer, data
void AddTrainCommand(CLI::App* app, int* exit_code);       // train
void AddGeneratorCommands(CLI::App* app, int* exit_code);  // train-generator, describe
void AddAgentCommands(CLI::App* app, int* exit_code);      // run, shell, eval, export
void AddReportCommands(CLI::App* app, int* exit_code);     // compare, plot

}  // namespace higher
