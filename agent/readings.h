// What token ids say, decoded and parsed once per distinct text. A run's labels repeat a few
// thousand texts (the goals' training phrasings) hundreds of thousands of times; decoding and
// parsing each again was a fifth of describing and a tenth of the generator's training step.
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>

#include "envs/language.h"
#include "tokenizer/tokenizer.h"

namespace higher {

struct Reading {
  std::string text;    // the tokenizer's decoding
  ParseResult parsed;  // Parse(text)
};

// Not thread-safe: each thread that reads keeps its own.
class Readings {
 public:
  explicit Readings(const Tokenizer& tokenizer) : tokenizer_(&tokenizer) {}
  // The reading of ids[0, count). The reference holds until the next call.
  const Reading& Read(const int32_t* ids, int count);
  size_t size() const { return by_ids_.size(); }

  // Past this many distinct texts (a token decoder's own text can be any) the memo starts over.
  static constexpr size_t kMaxTexts = 1 << 16;

 private:
  const Tokenizer* tokenizer_;
  std::unordered_map<std::string, Reading> by_ids_;  // key: the ids' bytes
};

}  // namespace higher
