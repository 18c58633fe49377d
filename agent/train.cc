#include "agent/train.h"

#include <fstream>

#include "agent/training_run.h"
#include "envs/language.h"

namespace higher {

nlohmann::json Train(const TrainOptions& options) {
  TrainingRun run(options);
  return run.Run();
}

std::vector<nlohmann::json> ReadMetricsLines(const std::string& run) {
  const std::string path = run + "/metrics.jsonl";
  std::ifstream in(path);
  std::vector<nlohmann::json> lines;
  int number = 0;
  for (std::string line; std::getline(in, line);) {
    ++number;
    if (line.empty()) continue;
    try {
      lines.push_back(nlohmann::json::parse(line));
    } catch (const nlohmann::json::parse_error& e) {
      throw std::runtime_error(path + ":" + std::to_string(number) + ": not JSON (" + e.what() + ")");
    }
  }
  return lines;
}

std::vector<std::pair<std::string, Goal>> ReadInstructionFile(const std::string& path,
                                                              std::vector<std::string>* bad_lines) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open instruction file");
  std::vector<std::pair<std::string, Goal>> instructions;
  std::vector<std::string> bad;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (NormalizeText(line).empty() || line.find_first_not_of(" \t") == line.find('#')) continue;
    const ParseResult parsed = Parse(line);
    if (parsed.ok) {
      instructions.emplace_back(parsed.reading, parsed.goal);
      continue;
    }
    // Every bad line, each with the parser's error and (the first kSuggestedLines, ~20 ms
    // each) the nearest instruction it takes.
    constexpr size_t kSuggestedLines = 20;
    const std::string closest = bad.size() < kSuggestedLines ? ClosestInstruction(line) : "";
    bad.push_back(path + ":" + std::to_string(line_number) + ": " + parsed.error.message +
                  (closest.empty() ? "" : "; did you mean: \"" + closest + "\"?"));
  }
  if (bad_lines != nullptr) {
    *bad_lines = std::move(bad);
    return instructions;
  }
  if (!bad.empty()) throw std::runtime_error(Join(bad, "\n"));
  if (instructions.empty()) throw std::runtime_error(path + ": no instructions");
  return instructions;
}

}  // namespace higher
