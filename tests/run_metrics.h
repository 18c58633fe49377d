// A run's metrics.jsonl as tests compare it.
#pragma once

#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace higher {

// The lines without the fields that measure wall time: what must be the same for the same run,
// interrupted or not.
inline std::vector<std::string> MetricsWithoutWallTime(const std::string& run) {
  std::ifstream in(run + "/metrics.jsonl");
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    nlohmann::json parsed = nlohmann::json::parse(line);
    for (const char* key : {"wall_s", "time_s", "peak_rss_mb"}) parsed.erase(key);
    lines.push_back(parsed.dump());
  }
  return lines;
}

}  // namespace higher
