// Reads a JSON object into a config struct, field by field: wrong types and unknown keys are
// errors that name the key (and, for a misspelt key, the nearest valid one).
#pragma once

#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace higher {

// Any invalid configuration: the message names where (e.g. "env.num_blocks") and what was expected.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class JsonFields {
 public:
  // `where` prefixes every message, e.g. "config.json: env".
  JsonFields(const nlohmann::json& object, std::string where);

  // Each Read leaves *out untouched when the key is absent (the default stands).
  void Read(const std::string& key, int* out);
  void Read(const std::string& key, double* out);
  void Read(const std::string& key, bool* out);
  void Read(const std::string& key, std::string* out);
  // The sub-object at key, or null when absent; its own keys are checked by its own JsonFields.
  const nlohmann::json* Object(const std::string& key);

  // Throws for the first key that no Read asked for.
  void RejectUnknownKeys() const;

  // A message prefix for a value error at key: "<where>.<key>".
  std::string Name(const std::string& key) const { return where_ + "." + key; }
  const std::string& where() const { return where_; }

 private:
  const nlohmann::json* Find(const std::string& key, const char* expected_type,
                             bool (nlohmann::json::*is_type)() const noexcept);

  const nlohmann::json& object_;
  std::string where_;
  std::set<std::string> known_;
};

// Throws ConfigError("<name>: <what>") unless ok.
void Require(bool ok, const std::string& name, const std::string& what);
// A whole-number key's range: ConfigError("<name>: expected a whole number from LOW to HIGH,
// got VALUE") outside it. The config readers bound every size and count this way.
void RequireWithin(int64_t value, int64_t low, int64_t high, const std::string& name);

// "expected "a", "b" or "c", got "x"": the message for text outside its choices.
std::string ChoicesMessage(const std::vector<std::string>& choices, const std::string& got);

// "expected a number in (0, 1], got 2" (or "a positive number" for (0, largest]): the message for
// a number outside its range.
std::string RangeMessage(double low, double high, bool low_open, bool high_open, double value);

// Parses a whole JSON file; a syntax error names the file, line and column.
nlohmann::json ReadJsonFile(const std::string& path);

}  // namespace higher
