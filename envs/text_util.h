// Small text helpers shared by the instruction parser and the config readers.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace higher {

// Edit distance between two words, an adjacent transposition counting as one edit.
int EditDistance(std::string_view a, std::string_view b);

// The candidate closest to `word` by edit distance, or "" when none is within
// max(1, |word| / 3) edits — far-off suggestions confuse more than they help.
std::string ClosestWord(std::string_view word, const std::vector<std::string>& candidates);

// Joins with a separator: Join({"a","b"}, ", ") == "a, b".
std::string Join(const std::vector<std::string>& parts, std::string_view separator);

}  // namespace higher
