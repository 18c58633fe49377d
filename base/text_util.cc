#include "base/text_util.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <limits>

namespace higher {

int EditDistance(std::string_view a, std::string_view b) {
  // Optimal string alignment: insertions, deletions, substitutions and adjacent
  // transpositions ("rde" -> "red") cost 1. Three rows of the table suffice.
  std::vector<int> before(b.size() + 1), previous(b.size() + 1), row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) previous[j] = static_cast<int>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    row[0] = static_cast<int>(i);
    for (size_t j = 1; j <= b.size(); ++j) {
      const int substitute = previous[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      row[j] = std::min({previous[j] + 1, row[j - 1] + 1, substitute});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) {
        row[j] = std::min(row[j], before[j - 2] + 1);
      }
    }
    std::swap(before, previous);
    std::swap(previous, row);
  }
  return previous[b.size()];
}

std::string ClosestWord(std::string_view word, const std::vector<std::string>& candidates) {
  const int limit = std::max<int>(1, static_cast<int>(word.size()) / 3);
  std::string best;
  int best_distance = limit + 1;
  for (const std::string& candidate : candidates) {
    const int distance = EditDistance(word, candidate);
    if (distance < best_distance) {
      best_distance = distance;
      best = candidate;
    }
  }
  return best;
}

std::string Join(const std::vector<std::string>& parts, std::string_view separator) {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) out += separator;
    out += parts[i];
  }
  return out;
}

std::string ShellCommand(const std::vector<std::string>& arguments) {
  std::string line;
  for (const std::string& argument : arguments) {
    const bool safe = !argument.empty() && argument.find_first_not_of(
        "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_./=:,+-@%") == std::string::npos;
    if (!line.empty()) line += ' ';
    if (safe) {
      line += argument;
      continue;
    }
    line += '\'';
    for (const char c : argument) line += c == '\'' ? std::string("'\\''") : std::string(1, c);
    line += '\'';
  }
  return line;
}

std::string Quoted(std::string_view text, size_t max_bytes) {
  // Where to cut: not inside a UTF-8 sequence (continuation bytes are 10xxxxxx).
  size_t shown = std::min(text.size(), max_bytes);
  while (shown > 0 && shown < text.size() && (static_cast<unsigned char>(text[shown]) & 0xC0) == 0x80) --shown;
  std::string out = "\"";
  auto escape = [&](unsigned char byte) {
    char code[5];
    std::snprintf(code, sizeof(code), "\\x%02x", byte);
    out += code;
  };
  // The length of the well-formed UTF-8 sequence at i, or 0: a stray byte such as 0x9b (an
  // 8-bit CSI to some terminals) is escaped, never sent raw.
  auto sequence = [&](size_t i) -> size_t {
    const auto lead = static_cast<unsigned char>(text[i]);
    const size_t length = lead >= 0xC2 && lead <= 0xDF ? 2 : lead >= 0xE0 && lead <= 0xEF ? 3 : lead >= 0xF0 && lead <= 0xF4 ? 4 : 0;
    if (length == 0 || i + length > shown) return 0;
    for (size_t k = 1; k < length; ++k) {
      if ((static_cast<unsigned char>(text[i + k]) & 0xC0) != 0x80) return 0;
    }
    return length;
  };
  for (size_t i = 0; i < shown; ++i) {
    const auto byte = static_cast<unsigned char>(text[i]);
    if (byte < 0x20 || byte == 0x7F) {
      escape(byte);
    } else if (byte == '"' || byte == '\\') {
      out += '\\';
      out += static_cast<char>(byte);
    } else if (byte < 0x80) {
      out += static_cast<char>(byte);
    } else if (const size_t length = sequence(i); length == 0) {
      escape(byte);
    } else if (byte == 0xC2 && static_cast<unsigned char>(text[i + 1]) <= 0x9F) {  // U+0080..U+009F: C1 controls
      escape(byte);
      escape(static_cast<unsigned char>(text[++i]));
    } else {
      out.append(text.substr(i, length));
      i += length - 1;
    }
  }
  out += '"';
  if (shown < text.size()) out += " (and " + std::to_string(text.size() - shown) + " more bytes)";
  return out;
}

bool ParseSeed(std::string_view text, uint64_t* seed) {
  if (text.empty() || text.size() > 20 || text.find_first_not_of("0123456789") != std::string_view::npos) return false;
  uint64_t value = 0;
  for (const char digit : text) {
    const uint64_t d = static_cast<uint64_t>(digit - '0');
    if (value > (std::numeric_limits<uint64_t>::max() - d) / 10) return false;  // past 2^64 - 1
    value = value * 10 + d;
  }
  *seed = value;
  return true;
}

std::vector<TextWord> SplitWords(std::string_view text) {
  std::vector<TextWord> words;
  for (size_t i = 0; i < text.size();) {
    const unsigned char ch = static_cast<unsigned char>(text[i]);
    if (!(std::isalnum(ch) || ch >= 0x80)) {
      ++i;
      continue;
    }
    TextWord word{"", static_cast<int>(i)};
    while (i < text.size()) {
      const unsigned char c = static_cast<unsigned char>(text[i]);
      if (!(std::isalnum(c) || c >= 0x80)) break;
      word.text += static_cast<char>(c < 0x80 ? std::tolower(c) : c);
      ++i;
    }
    words.push_back(std::move(word));
  }
  return words;
}

std::string NormalizeText(std::string_view text) {
  std::string normalized;
  for (const TextWord& word : SplitWords(text)) {
    if (!normalized.empty()) normalized += ' ';
    normalized += word.text;
  }
  return normalized;
}

std::string WrapToWidth(std::string_view text, int max_width, const std::function<int(unsigned char)>& width_of) {
  std::string wrapped;
  int line_width = 0;
  const int space = width_of(' ');
  for (size_t start = 0; start < text.size();) {
    // The next word, and what it would cost on this line.
    if (text[start] == ' ') {
      ++start;
      continue;
    }
    size_t end = text.find(' ', start);
    if (end == std::string_view::npos) end = text.size();
    int word_width = 0;
    for (size_t i = start; i < end; ++i) word_width += width_of(static_cast<unsigned char>(text[i]));
    if (line_width > 0 && line_width + space + word_width > max_width) {
      wrapped += '\n';
      line_width = 0;
    } else if (line_width > 0) {
      wrapped += ' ';
      line_width += space;
    }
    // A word wider than a whole line goes character by character.
    for (size_t i = start; i < end; ++i) {
      const int w = width_of(static_cast<unsigned char>(text[i]));
      if (line_width > 0 && line_width + w > max_width) {
        wrapped += '\n';
        line_width = 0;
      }
      wrapped += text[i];
      line_width += w;
    }
    start = end;
  }
  return wrapped;
}

}  // namespace higher
