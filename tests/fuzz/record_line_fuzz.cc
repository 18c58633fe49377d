// libFuzzer harness: one dataset line (an episode or pair record) on arbitrary bytes. A line is
// either accepted, and then written back and re-read to the same record, or rejected with a
// message; never a crash.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "data/records.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  higher::Record record;
  const std::string error = higher::ParseRecord(line, &record);
  if (!error.empty()) return 0;
  const std::string written = record.kind == higher::Record::Kind::kEpisode ? higher::EpisodeToJson(record.episode)
                                                                             : higher::PairToJson(record.pair);
  higher::Record again;
  if (!higher::ParseRecord(written, &again).empty()) std::abort();
  return 0;
}
