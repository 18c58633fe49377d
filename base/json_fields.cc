#include "base/json_fields.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "base/file_util.h"
#include "base/text_util.h"

namespace higher {

JsonFields::JsonFields(const nlohmann::json& object, std::string where)
    : object_(object), where_(std::move(where)) {
  if (!object_.is_object()) {
    throw ConfigError(where_ + ": expected a JSON object, got " + object_.type_name());
  }
}

const nlohmann::json* JsonFields::Find(const std::string& key, const char* expected_type,
                                       bool (nlohmann::json::*is_type)() const noexcept) {
  known_.insert(key);
  auto it = object_.find(key);
  if (it == object_.end()) return nullptr;
  if (!((*it).*is_type)()) {
    // As JSON in ASCII (bytes that are not UTF-8 become U+FFFD rather than an exception from
    // dump), cut after 80 characters like any input a message shows.
    std::string shown = it->dump(-1, ' ', /*ensure_ascii=*/true, nlohmann::json::error_handler_t::replace);
    if (shown.size() > 80) shown = shown.substr(0, 80) + "... (" + std::to_string(shown.size() - 80) + " more characters)";
    throw ConfigError(Name(key) + ": expected " + expected_type + ", got " + shown);
  }
  return &*it;
}

void JsonFields::Read(const std::string& key, int* out) {
  const nlohmann::json* value = Find(key, "an integer", &nlohmann::json::is_number_integer);
  if (value == nullptr) return;
  const auto wide = value->get<long long>();
  Require(wide >= -2147483647LL && wide <= 2147483647LL, Name(key), "integer out of range");
  *out = static_cast<int>(wide);
}

void JsonFields::Read(const std::string& key, double* out) {
  const nlohmann::json* value = Find(key, "a number", &nlohmann::json::is_number);
  if (value != nullptr) *out = value->get<double>();
}

void JsonFields::Read(const std::string& key, bool* out) {
  const nlohmann::json* value = Find(key, "true or false", &nlohmann::json::is_boolean);
  if (value != nullptr) *out = value->get<bool>();
}

void JsonFields::Read(const std::string& key, std::string* out) {
  const nlohmann::json* value = Find(key, "a string", &nlohmann::json::is_string);
  if (value != nullptr) *out = value->get<std::string>();
}

const nlohmann::json* JsonFields::Object(const std::string& key) {
  return Find(key, "an object", &nlohmann::json::is_object);
}

void JsonFields::RejectUnknownKeys() const {
  const std::vector<std::string> known(known_.begin(), known_.end());
  for (auto it = object_.begin(); it != object_.end(); ++it) {
    if (known_.count(it.key())) continue;
    std::string message = where_ + ": unknown key " + Quoted(it.key());
    const std::string closest = ClosestWord(it.key(), known);
    if (!closest.empty()) message += " (did you mean \"" + closest + "\"?)";
    message += "; valid keys: " + Join(known, ", ");
    throw ConfigError(message);
  }
}

void Require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw ConfigError(name + ": " + what);
}

void RequireWithin(int64_t value, int64_t low, int64_t high, const std::string& name) {
  Require(value >= low && value <= high, name,
          "expected a whole number from " + std::to_string(low) + " to " + std::to_string(high) + ", got " +
              std::to_string(value));
}

namespace {

// "PATH:LINE:COLUMN" of a byte offset into a file's content: what an editor jumps to.
std::string Position(const std::string& path, const std::string& content, size_t offset) {
  offset = std::min(offset, content.size());
  int line = 1, column = 1;
  for (size_t i = 0; i < offset; ++i) {
    if (content[i] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  return path + ":" + std::to_string(line) + ":" + std::to_string(column);
}

}  // namespace

nlohmann::json ReadJsonFile(const std::string& path) {
  // Read to a bound: a config is a few kilobytes, and /dev/zero would never end (#37).
  constexpr size_t kMaxConfigBytes = 1 << 20;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot open file");
  std::string content(kMaxConfigBytes + 1, '\0');
  in.read(content.data(), static_cast<std::streamsize>(content.size()));
  if (in.bad()) throw ConfigError(path + ": cannot read file");
  content.resize(static_cast<size_t>(in.gcount()));
  if (content.size() > kMaxConfigBytes) {
    throw ConfigError(path + ": more than " + std::to_string(kMaxConfigBytes) + " bytes (expected a JSON config of a few kilobytes)");
  }
  // A key twice in one object is refused: JSON readers keep one of the two silently (#37).
  std::vector<std::set<std::string>> keys_of_open_objects;
  std::string duplicate;
  const nlohmann::json::parser_callback_t check_keys = [&](int, nlohmann::json::parse_event_t event, nlohmann::json& value) {
    using Event = nlohmann::json::parse_event_t;
    if (event == Event::object_start) keys_of_open_objects.emplace_back();
    if (event == Event::object_end && !keys_of_open_objects.empty()) keys_of_open_objects.pop_back();
    if (event == Event::key && !keys_of_open_objects.empty() && !keys_of_open_objects.back().insert(value.get<std::string>()).second &&
        duplicate.empty()) {
      duplicate = value.get<std::string>();
    }
    return true;
  };
  try {
    nlohmann::json parsed = nlohmann::json::parse(content, check_keys);
    if (!duplicate.empty()) {
      throw ConfigError(path + ": key " + Quoted(duplicate) + " appears twice in one object; keep one of them");
    }
    return parsed;
  } catch (const nlohmann::json::parse_error& e) {
    const std::string what = e.what();
    const size_t detail = what.find("syntax error");
    throw ConfigError(Position(path, content, e.byte == 0 ? 0 : e.byte - 1) + ": invalid JSON" +
                      (detail == std::string::npos ? "" : ": " + what.substr(detail)));
  } catch (const nlohmann::json::out_of_range& e) {
    // A number past a double's range ("1e999"): nlohmann names the number, not where it is.
    const std::string what = e.what();
    const size_t open = what.find('\''), close = what.rfind('\'');
    const std::string number = open != std::string::npos && close > open ? what.substr(open + 1, close - open - 1) : "";
    const size_t at = number.empty() ? std::string::npos : content.find(number);
    throw ConfigError((at == std::string::npos ? path : Position(path, content, at)) + ": number " + Quoted(number) +
                      " is out of range (JSON numbers here must fit a double)");
  }
}

std::string ChoicesMessage(const std::vector<std::string>& choices, const std::string& got) {
  std::string expected;
  for (size_t i = 0; i < choices.size(); ++i) {
    expected += (i == 0 ? "" : i + 1 == choices.size() ? " or " : ", ") + Quoted(choices[i]);
  }
  return "expected " + expected + ", got " + Quoted(got);
}

std::string RangeMessage(double low, double high, bool low_open, bool high_open, double value) {
  char text[128];
  if (low == 0 && low_open && high == std::numeric_limits<double>::max()) {
    std::snprintf(text, sizeof(text), "expected a positive number, got %g", value);
  } else {
    std::snprintf(text, sizeof(text), "expected a number in %c%g, %g%c, got %g", low_open ? '(' : '[', low, high,
                  high_open ? ')' : ']', value);
  }
  return text;
}

}  // namespace higher
