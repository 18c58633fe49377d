// Small text helpers shared by the instruction parser and the config readers.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace higher {

// Edit distance between two words, an adjacent transposition counting as one edit.
int EditDistance(std::string_view a, std::string_view b);

// The candidate closest to `word` by edit distance, or "" when none is within
// max(1, |word| / 3) edits — far-off suggestions confuse more than they help.
std::string ClosestWord(std::string_view word, const std::vector<std::string>& candidates);

// `text` as an error message shows input: in double quotes, with control bytes, DEL and the
// C1 controls shown as \xHH (so a message stays one line and cannot drive the terminal), and cut
// after `max_bytes` (at a character boundary) with the number of bytes left out.
std::string Quoted(std::string_view text, size_t max_bytes = 80);

// A seed as written: a decimal whole number from 0 to 2^64 - 1, digits only (so "-1", "1e23"
// and "12abc" are not seeds). False when `text` is none.
bool ParseSeed(std::string_view text, uint64_t* seed);

// A word of a text: lower-cased, and the byte offset where it starts.
struct TextWord {
  std::string text;
  int column;
};
// The words of a text. Word characters are ASCII letters and digits and any non-ASCII byte (so
// an unknown non-ASCII word is reported, not silently dropped); all else separates words.
std::vector<TextWord> SplitWords(std::string_view text);

// Lower case, words separated by single spaces, punctuation dropped: the form the parser
// reads and the tokenizer sees.
std::string NormalizeText(std::string_view text);

// The text's words in lines no wider than max_width (each character's width from width_of),
// joined by '\n'; a word wider than a line is broken where it must be.
std::string WrapToWidth(std::string_view text, int max_width, const std::function<int(unsigned char)>& width_of);

// Joins with a separator: Join({"a","b"}, ", ") == "a, b".
std::string Join(const std::vector<std::string>& parts, std::string_view separator);

// Arguments as one line a POSIX shell reads back as the same arguments: each left bare when it
// is only safe characters, else in single quotes (a quote inside as '\'').
std::string ShellCommand(const std::vector<std::string>& arguments);

}  // namespace higher
