#include "agent/readings.h"

namespace higher {

const Reading& Readings::Read(const int32_t* ids, int count) {
  std::string key(reinterpret_cast<const char*>(ids), static_cast<size_t>(count) * sizeof(int32_t));
  if (const auto found = by_ids_.find(key); found != by_ids_.end()) return found->second;
  if (by_ids_.size() >= kMaxTexts) by_ids_.clear();
  Reading reading;
  reading.text = tokenizer_->Decode(ids, count);
  reading.parsed = Parse(reading.text);
  return by_ids_.emplace(std::move(key), std::move(reading)).first->second;
}

}  // namespace higher
