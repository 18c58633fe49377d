// A config struct's keys declared once, as a table: the JSON key, the member it fills, and its
// range (numbers) or its choices (text). One table drives reading (types, unknown keys),
// checking, writing back to JSON, and the test that configs/default.json and docs/config.md
// agree with the struct's defaults. The default itself is the member's initializer.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/json_fields.h"

namespace higher {

enum class FieldType { kInt, kNumber, kBool, kText };

template <typename Config>
struct ConfigField {
  std::string key;
  FieldType type = FieldType::kInt;
  int Config::*int_value = nullptr;
  double Config::*number_value = nullptr;
  bool Config::*bool_value = nullptr;
  std::string Config::*text_value = nullptr;
  // A text key held as an enum: how to write and read it (instead of text_value).
  std::string (*get_text)(const Config&) = nullptr;
  void (*set_text)(Config*, const std::string&) = nullptr;
  double low = 0, high = 0;          // int and number keys: the range, both ends included ...
  bool low_open = false, high_open = false;  // ... unless open (number keys)
  std::vector<std::string> choices;  // text keys: the values allowed (empty: any text)
};

template <typename Config>
ConfigField<Config> NewField(const char* key, FieldType type, double low = 0, double high = 0) {
  ConfigField<Config> field;
  field.key = key;
  field.type = type;
  field.low = low;
  field.high = high;
  return field;
}

template <typename Config>
ConfigField<Config> IntKey(const char* key, int Config::*value, int low, int high) {
  ConfigField<Config> field = NewField<Config>(key, FieldType::kInt, low, high);
  field.int_value = value;
  return field;
}

// Which ends of a number key's range are in it.
enum class Ends { kClosed, kLowOpen, kHighOpen, kOpen };

template <typename Config>
ConfigField<Config> NumberKey(const char* key, double Config::*value, double low, double high, Ends ends = Ends::kClosed) {
  ConfigField<Config> field = NewField<Config>(key, FieldType::kNumber, low, high);
  field.number_value = value;
  field.low_open = ends == Ends::kLowOpen || ends == Ends::kOpen;
  field.high_open = ends == Ends::kHighOpen || ends == Ends::kOpen;
  return field;
}

template <typename Config>
ConfigField<Config> BoolKey(const char* key, bool Config::*value) {
  ConfigField<Config> field = NewField<Config>(key, FieldType::kBool);
  field.bool_value = value;
  return field;
}

template <typename Config>
ConfigField<Config> TextKey(const char* key, std::string Config::*value, std::vector<std::string> choices = {}) {
  ConfigField<Config> field = NewField<Config>(key, FieldType::kText);
  field.text_value = value;
  field.choices = std::move(choices);
  return field;
}

template <typename Config>
ConfigField<Config> EnumKey(const char* key, std::string (*get)(const Config&), void (*set)(Config*, const std::string&),
                            std::vector<std::string> choices) {
  ConfigField<Config> field = NewField<Config>(key, FieldType::kText);
  field.get_text = get;
  field.set_text = set;
  field.choices = std::move(choices);
  return field;
}

// The field's value in a config, as JSON.
template <typename Config>
nlohmann::json FieldValue(const ConfigField<Config>& field, const Config& config) {
  switch (field.type) {
    case FieldType::kInt: return config.*field.int_value;
    case FieldType::kNumber: return config.*field.number_value;
    case FieldType::kBool: return config.*field.bool_value;
    case FieldType::kText: return field.get_text != nullptr ? field.get_text(config) : config.*field.text_value;
  }
  return nullptr;
}

// Every int and number field within its range, in table order; the first outside throws
// ConfigError naming "<where>.<key>". The upper bounds keep a typo from allocating the machine's
// memory or running without end (docs/config.md lists them).
template <typename Config>
void CheckFieldRanges(const std::vector<ConfigField<Config>>& fields, const Config& config, const std::string& where) {
  for (const ConfigField<Config>& field : fields) {
    const std::string name = where + "." + field.key;
    if (field.type == FieldType::kInt) {
      RequireWithin(config.*field.int_value, static_cast<int64_t>(field.low), static_cast<int64_t>(field.high), name);
    } else if (field.type == FieldType::kNumber) {
      const double value = config.*field.number_value;
      const bool above = field.low_open ? value > field.low : value >= field.low;
      const bool below = field.high_open ? value < field.high : value <= field.high;
      Require(std::isfinite(value) && above && below, name,
              RangeMessage(field.low, field.high, field.low_open, field.high_open, value));
    }
  }
}

// Reads every field present (the others keep their defaults), refusing wrong types, text
// outside its choices and unknown keys, then every number outside its range (CheckFieldRanges).
template <typename Config>
void ReadFields(const std::vector<ConfigField<Config>>& fields, JsonFields* json, Config* config) {
  for (const ConfigField<Config>& field : fields) {
    switch (field.type) {
      case FieldType::kInt: json->Read(field.key, &(config->*field.int_value)); break;
      case FieldType::kNumber: json->Read(field.key, &(config->*field.number_value)); break;
      case FieldType::kBool: json->Read(field.key, &(config->*field.bool_value)); break;
      case FieldType::kText: {
        std::string text = FieldValue(field, *config).template get<std::string>();
        json->Read(field.key, &text);
        bool allowed = field.choices.empty();
        for (const std::string& choice : field.choices) allowed = allowed || text == choice;
        Require(allowed, json->Name(field.key), ChoicesMessage(field.choices, text));
        if (field.set_text != nullptr) {
          field.set_text(config, text);
        } else {
          config->*field.text_value = text;
        }
        break;
      }
    }
  }
  json->RejectUnknownKeys();
  CheckFieldRanges(fields, *config, json->where());
}

// A config read from its JSON section through its table.
template <typename Config>
Config ConfigFromJson(const std::vector<ConfigField<Config>>& fields, const nlohmann::json& json, const std::string& where) {
  Config config;
  JsonFields reader(json, where);
  ReadFields(fields, &reader, &config);
  return config;
}

// Every field's value, as the config's JSON object.
template <typename Config>
nlohmann::json FieldsToJson(const std::vector<ConfigField<Config>>& fields, const Config& config) {
  nlohmann::json json = nlohmann::json::object();
  for (const ConfigField<Config>& field : fields) json[field.key] = FieldValue(field, config);
  return json;
}

}  // namespace higher
