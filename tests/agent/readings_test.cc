#include "agent/readings.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "envs/language.h"

namespace higher {
namespace {

TEST(Readings, ReadIdsAsTheTokenizerDecodesAndTheGrammarParsesThem) {
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  Readings readings(tokenizer);
  for (const std::string text : {"push the red block left of the blue block", "push the green block to the back",
                                 "block the push red", ""}) {
    std::vector<int32_t> ids(tokenizer.max_length());
    const int count = tokenizer.EncodePadded(text, ids.data());
    for (int again = 0; again < 2; ++again) {
      const Reading& reading = readings.Read(ids.data(), count);
      EXPECT_EQ(reading.text, tokenizer.Decode(ids.data(), count));
      const ParseResult parsed = Parse(reading.text);
      ASSERT_EQ(reading.parsed.ok, parsed.ok) << text;
      if (parsed.ok) EXPECT_EQ(reading.parsed.goal, parsed.goal) << text;
    }
  }
  EXPECT_EQ(readings.size(), 4u);  // each text once
}

TEST(Readings, HoldsAtMostItsBoundOfTexts) {
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  Readings readings(tokenizer);
  // Distinct id triples, more than the bound: the memo starts over instead of growing.
  const size_t vocab = tokenizer.vocab_size();
  size_t largest = 0;
  for (size_t i = 0; i < Readings::kMaxTexts + 10; ++i) {
    const int32_t ids[3] = {static_cast<int32_t>(i % vocab), static_cast<int32_t>(i / vocab % vocab),
                            static_cast<int32_t>(i / vocab / vocab)};
    readings.Read(ids, 3);
    largest = std::max(largest, readings.size());
  }
  EXPECT_EQ(largest, Readings::kMaxTexts);
  EXPECT_LT(readings.size(), Readings::kMaxTexts);
}

}  // namespace
}  // namespace higher
