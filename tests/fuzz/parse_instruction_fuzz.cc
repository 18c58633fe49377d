// libFuzzer harness: the instruction parser on arbitrary bytes. A text either parses to a goal
// that realizes back to text parsing to the same goal, or fails with a message naming a position.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "envs/language.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const higher::ParseResult parsed = higher::Parse(text);
  if (parsed.ok) {
    const higher::ParseResult again = higher::Parse(higher::Describe(parsed.goal));
    if (!again.ok || higher::GoalKey(again.goal) != higher::GoalKey(parsed.goal)) std::abort();
  } else if (parsed.error.message.empty() || parsed.error.word_index < 0) {
    std::abort();
  }
  return 0;
}
