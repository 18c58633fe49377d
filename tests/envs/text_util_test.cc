#include "envs/text_util.h"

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

}  // namespace
}  // namespace higher
