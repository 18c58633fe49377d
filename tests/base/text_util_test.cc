#include "base/text_util.h"

#include <gtest/gtest.h>

namespace higher {
namespace {

TEST(TextUtil, EditDistance) {
  EXPECT_EQ(EditDistance("block", "block"), 0);
  EXPECT_EQ(EditDistance("blok", "block"), 1);
  EXPECT_EQ(EditDistance("", "abc"), 3);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3);
  EXPECT_EQ(EditDistance("rde", "red"), 1);
  EXPECT_EQ(EditDistance("ab", "ba"), 1);
}

TEST(TextUtil, ClosestWordOnlySuggestsNearMisses) {
  const std::vector<std::string> words = {"block", "cube", "box"};
  EXPECT_EQ(ClosestWord("blck", words), "block");
  EXPECT_EQ(ClosestWord("cub", words), "cube");
  EXPECT_EQ(ClosestWord("elephant", words), "");
  EXPECT_EQ(Join({"a", "b", "c"}, ", "), "a, b, c");
}

// Input shown in an error stays one short line that cannot drive a terminal (issue #19).
TEST(TextUtil, QuotedEscapesControlBytesAndCutsLongText) {
  EXPECT_EQ(Quoted("blok"), "\"blok\"");
  EXPECT_EQ(Quoted("red\x1b[31m\a\r\nblue"), "\"red\\x1b[31m\\x07\\x0d\\x0ablue\"");
  EXPECT_EQ(Quoted(std::string("a\0b", 3)), "\"a\\x00b\"");
  EXPECT_EQ(Quoted("say \"hi\" \\"), "\"say \\\"hi\\\" \\\\\"");
  EXPECT_EQ(Quoted("\xc2\x9b" "2J"), "\"\\xc2\\x9b2J\"");  // U+009B, the one-byte CSI
  EXPECT_EQ(Quoted("caf\xc3\xa9"), "\"caf\xc3\xa9\"");  // other UTF-8 passes
  // A byte outside a well-formed sequence is escaped: a raw 0x9b is an 8-bit CSI to some
  // terminals (#37: run, oracle check and shell echoed it).
  EXPECT_EQ(Quoted("red \x9b" "31m"), "\"red \\x9b31m\"");
  EXPECT_EQ(Quoted("\xc3(\xff"), "\"\\xc3(\\xff\"");
  EXPECT_EQ(Quoted("\xe2\x82\xac"), "\"\xe2\x82\xac\"");  // a whole three-byte sequence passes
  const std::string long_text(100000, 'x');
  EXPECT_EQ(Quoted(long_text), "\"" + std::string(80, 'x') + "\" (and 99920 more bytes)");
  // A cut never splits a character.
  EXPECT_EQ(Quoted("ab\xc3\xa9" "cd", 3), "\"ab\" (and 4 more bytes)");
}

TEST(TextUtil, ParseSeedTakesWholeNumbersOfSixtyFourBits) {
  uint64_t seed = 7;
  EXPECT_TRUE(ParseSeed("0", &seed));
  EXPECT_EQ(seed, 0u);
  EXPECT_TRUE(ParseSeed("18446744073709551615", &seed));
  EXPECT_EQ(seed, 18446744073709551615ULL);
  for (const char* bad : {"-1", "1e23", "18446744073709551616", "99999999999999999999", "", "12abc", " 1", "+1"}) {
    EXPECT_FALSE(ParseSeed(bad, &seed)) << bad;
  }
}

// Captions fit their frame (#21: "step 6: push the red bloc" was cut at a GIF's edge): every
// line fits the width, and the words are all there, in order.
TEST(TextUtil, WrapToWidthKeepsEveryLineWithinTheWidth) {
  const auto width = [](unsigned char c) { return c == 'm' ? 3 : 1; };
  EXPECT_EQ(WrapToWidth("step 6: push the red block left", 12, width), "step 6: push\nthe red\nblock left");
  EXPECT_EQ(WrapToWidth("short", 12, width), "short");
  EXPECT_EQ(WrapToWidth("mmmmm", 6, width), "mm\nmm\nm");  // a word wider than a line
  EXPECT_EQ(WrapToWidth("", 6, width), "");
  const std::string wrapped = WrapToWidth("move the red block into the front-left corner of the table", 20, width);
  size_t begin = 0;
  for (size_t end; begin <= wrapped.size(); begin = end + 1) {
    end = std::min(wrapped.find('\n', begin), wrapped.size());
    int line = 0;
    for (size_t i = begin; i < end; ++i) line += width(static_cast<unsigned char>(wrapped[i]));
    EXPECT_LE(line, 20) << wrapped;
  }
}

TEST(TextUtil, ShellCommandQuotesWhatTheShellWouldSplitOrExpand) {
  EXPECT_EQ(ShellCommand({"./build/higher", "train", "--steps", "80000", "--set", "agent.gamma=0.5"}),
            "./build/higher train --steps 80000 --set agent.gamma=0.5");
  EXPECT_EQ(ShellCommand({"--set", R"(env.task_weights={"relation": 1})", "it's", ""}),
            R"(--set 'env.task_weights={"relation": 1}' 'it'\''s' '')");
  EXPECT_EQ(ShellCommand({"$HOME", "a*", "x;y"}), R"('$HOME' 'a*' 'x;y')");
}

}  // namespace
}  // namespace higher
