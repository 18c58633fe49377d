// higher: teach language-conditioned agents with hindsight. The command files register their
// subcommands (command_line.h); main parses and turns errors into one line and an exit code.
#include <iostream>

#include <CLI/CLI.hpp>

#include "cli/command_line.h"
#include "cli/commands.h"
#include "base/file_util.h"
#include "base/json_fields.h"
#include "envs/render.h"
#include "base/text_util.h"

namespace {

// For a word where a command was expected ("higher frobnicate", "higher bench frob"): that word
// and the commands known there, instead of CLI11's "A subcommand is required". Empty when the
// parse failed otherwise.
std::string UnknownCommandMessage(CLI::App& app) {
  CLI::App* at = &app;
  for (std::vector<CLI::App*> used = at->get_subcommands(); !used.empty(); used = at->get_subcommands()) {
    at = used.front();
  }
  const std::vector<CLI::App*> known = at->get_subcommands([](CLI::App*) { return true; });
  const std::vector<std::string> rest = at->remaining();
  if (known.empty() || rest.empty() || rest.front().rfind("-", 0) == 0) return "";
  std::string names;
  for (const CLI::App* command : known) names += (names.empty() ? "" : ", ") + command->get_name();
  const std::string where = at == &app ? "" : at->get_name() + " ";
  return "unknown command " + higher::Quoted(where + rest.front()) + " (known: " + names + ")";
}

// --help shows each option's default, except where it says nothing: an empty list's "[]", a
// required option's, and one whose description says its default in words ("the run's").
void HideEmptyDefaults(CLI::App* app) {
  for (CLI::Option* option : app->get_options()) {
    if (option->get_default_str() == "[]" || option->get_required() ||
        option->get_description().find("(default") != std::string::npos) {
      option->default_str("");
    }
  }
  for (CLI::App* command : app->get_subcommands([](CLI::App*) { return true; })) HideEmptyDefaults(command);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace higher;
  CLI::App app{"higher: language-conditioned agents trained with hindsight (HIGhER) in a MuJoCo block world"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();  // --help shows each default
  RememberArguments(argc, argv);
  int exit_code = 0;

  AddWorldCommands(&app, &exit_code);
  AddBenchCommands(&app, &exit_code);
  AddDataCommands(&app, &exit_code);
  AddTrainCommand(&app, &exit_code);
  AddGeneratorCommands(&app, &exit_code);
  AddAgentCommands(&app, &exit_code);
  AddReportCommands(&app, &exit_code);
  HideEmptyDefaults(&app);

  // Usage errors: one line and exit 2. Errors of the commands themselves: one line, exit 1
  // (oracle check's "false" is also 1, but prints its verdict on stdout instead).
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    std::cout << app.help("", CLI::AppFormatMode::All);
    return 0;
  } catch (const CLI::ParseError& e) {
    const std::string unknown = UnknownCommandMessage(app);
    WriteStderrLine("higher: " + (unknown.empty() ? std::string(e.what()) : unknown) + " (see --help)");
    return 2;
  } catch (const ConfigError& e) {
    WriteStderrLine(std::string("higher: config error: ") + e.what());
    return 2;
  } catch (const std::exception& e) {
    WriteStderrLine(std::string("higher: error: ") + e.what());
    return 1;
  }
  return exit_code;
}
