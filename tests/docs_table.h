// For the config tests: the rows of one table of docs/config.md, held to a config's field
// table, and the error message of reading a section.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "base/config_fields.h"
#include "base/json_fields.h"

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

// The ConfigError message of reading a config section, or "" when it is accepted.
template <typename Read>
std::string ConfigErrorFor(const Read& read) {
  try {
    read();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

// A whole number as docs/config.md writes it: "1024", "50,000,000" or "10^9".
inline double DocsNumber(std::string text) {
  text.erase(std::remove(text.begin(), text.end(), ','), text.end());
  const size_t power = text.find('^');
  if (power == std::string::npos) return std::stod(text);
  return std::pow(std::stod(text.substr(0, power)), std::stod(text.substr(power + 1)));
}

// A config's field table against configs/default.json's `section` (exactly its keys) and the
// docs/config.md table under `heading`: a row per key with its type, its default and, for whole
// numbers, its range "LOW..HIGH", and no row for a key that is not there.
// `other_keys`: keys of the section read outside the table (e.g. env.task_weights, an object).
template <typename Config>
void ExpectFieldTableAgrees(const std::vector<ConfigField<Config>>& fields, const std::string& section,
                            const std::string& heading, const std::set<std::string>& other_keys = {}) {
  const nlohmann::json file = ReadJsonFile(std::string(HIGHER_SOURCE_DIR) + "/configs/default.json").at(section);
  const std::map<std::string, DocsRow> docs = DocsConfigTable(std::string(HIGHER_SOURCE_DIR) + "/docs/config.md", heading);
  const Config defaults;
  std::set<std::string> keys = other_keys;
  for (const ConfigField<Config>& field : fields) {
    SCOPED_TRACE(field.key);
    keys.insert(field.key);
    EXPECT_TRUE(file.contains(field.key)) << "configs/default.json";
    if (docs.count(field.key) == 0) {
      ADD_FAILURE() << "docs/config.md has no row";
      continue;
    }
    const DocsRow& row = docs.at(field.key);
    const char* type = field.type == FieldType::kInt      ? "int"
                       : field.type == FieldType::kNumber ? "number"
                       : field.type == FieldType::kBool   ? "bool"
                                                          : "string";
    EXPECT_EQ(row.type, type);
    const nlohmann::json value = FieldValue(field, defaults), written = nlohmann::json::parse(row.default_text);
    if (value.is_number()) {
      EXPECT_DOUBLE_EQ(written.get<double>(), value.get<double>()) << row.default_text;
    } else {
      EXPECT_EQ(written, value);
    }
    if (field.type == FieldType::kInt) {
      std::smatch range;
      if (!std::regex_search(row.meaning, range, std::regex("([0-9][0-9,^]*)\\.\\.([0-9][0-9,^]*)"))) {
        ADD_FAILURE() << "no range LOW..HIGH in: " << row.meaning;
        continue;
      }
      EXPECT_EQ(DocsNumber(range[1]), field.low);
      EXPECT_EQ(DocsNumber(range[2]), field.high);
    }
  }
  for (const auto& [key, row] : docs) EXPECT_EQ(keys.count(key), 1u) << key << ": a docs row for no key";
  EXPECT_EQ(file.size(), keys.size()) << "configs/default.json has keys the table does not";
}

}  // namespace higher
