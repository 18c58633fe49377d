// The rows of one table of docs/config.md, for the tests that hold it to a config's field table.
#pragma once

#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace higher {

struct DocsRow {
  std::string type, default_text, meaning;
};

// The rows `| `key` | type | default | meaning |` of the table under the heading that starts
// with `heading` (e.g. "## agent"), by key.
inline std::map<std::string, DocsRow> DocsConfigTable(const std::string& path, const std::string& heading) {
  std::ifstream in(path);
  std::map<std::string, DocsRow> rows;
  bool inside = false;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("## ", 0) == 0) inside = line.rfind(heading, 0) == 0;
    if (!inside || line.rfind("| `", 0) != 0) continue;
    std::vector<std::string> cells;
    size_t start = 1;
    // Cells split at " | " (a "\|" inside a cell is text).
    for (size_t bar = line.find(" | ", start); bar != std::string::npos; bar = line.find(" | ", start)) {
      cells.push_back(line.substr(start + (cells.empty() ? 1 : 0), bar - start - (cells.empty() ? 1 : 0)));
      start = bar + 3;
    }
    cells.push_back(line.substr(start, line.size() - start - 2));
    if (cells.size() < 4) continue;
    const std::string key = cells[0].substr(1, cells[0].size() - 2);  // inside the backquotes
    rows[key] = {cells[1], cells[2], cells[3]};
  }
  return rows;
}

}  // namespace higher
