#include "tokenizer/tokenizer.h"

#include <gtest/gtest.h>

#include "envs/language.h"
#include "envs/oracle.h"

namespace higher {
namespace {

const Tokenizer& GrammarTokenizer() {
  static const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  return tokenizer;
}

// Every phrasing of the wider language fits the tokenizer of the core language (its max_length
// too: EncodePadded throws past it) and reads back as written.
TEST(Tokenizer, DecodeOfEncodeIsTheNormalisedTextForEveryPhrasing) {
  const Tokenizer& tokenizer = GrammarTokenizer();
  std::vector<int32_t> ids(tokenizer.max_length());
  int checked = 0;
  for (const Goal& goal : AllGoals()) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {  // held-out phrasings too
      const std::string text = Realize(goal, phrasing);
      const int length = tokenizer.EncodePadded(text, ids.data());
      ASSERT_EQ(tokenizer.Decode(ids.data(), length), NormalizeText(text)) << text;
      EXPECT_EQ(tokenizer.CountUnknown(text), 0) << text;
      ++checked;
    }
  }
  // 162 phrasings a goal: verb first with 9 verbs (81), fronted (36), statements (36), verbless (9).
  EXPECT_EQ(checked, 145 * 162);
}

// Every form the parse-only split draws fits the agent's max_length too, so that the split can
// be measured on any agent of the default config.
TEST(Tokenizer, EveryParseOnlyFormFitsTheAgentsLength) {
  const Tokenizer& tokenizer = GrammarTokenizer();
  std::vector<int32_t> ids(tokenizer.max_length());
  int longest = 0;
  for (const Goal& goal : AllGoals()) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
      if (phrasing.template_id != 0 || phrasing.verb >= 4) continue;  // the core phrasings
      for (const ParseOnlyForm form : ParseOnlyForms(goal.kind)) {
        const std::string text = RealizeParseOnly(goal, phrasing, form);
        longest = std::max(longest, tokenizer.EncodePadded(text, ids.data()));  // throws past max_length
      }
    }
  }
  EXPECT_LE(longest, tokenizer.max_length());
}

TEST(Tokenizer, PaddedEncodingHasBosEosAndPadding) {
  const Tokenizer& tokenizer = GrammarTokenizer();
  std::vector<int32_t> ids(tokenizer.max_length(), -7);
  const int length = tokenizer.EncodePadded("Push the red block near the blue block.", ids.data());
  ASSERT_GE(length, 3);
  EXPECT_EQ(ids[0], kBosId);
  EXPECT_EQ(ids[length - 1], kEosId);
  for (int i = length; i < tokenizer.max_length(); ++i) EXPECT_EQ(ids[i], kPadId);
  // Every grammar word is one piece at the default vocabulary size.
  EXPECT_EQ(length, 8 + 2);
  // Decoding stops at EOS, whatever follows.
  ids[length] = ids[1];
  EXPECT_EQ(tokenizer.Decode(ids.data(), tokenizer.max_length()), "push the red block near the blue block");
}

TEST(Tokenizer, TooLongTextIsAnError) {
  const Tokenizer& tokenizer = GrammarTokenizer();
  std::vector<int32_t> ids(tokenizer.max_length());
  std::string text;
  for (int i = 0; i < 30; ++i) text += "push ";
  EXPECT_THROW(tokenizer.EncodePadded(text, ids.data()), TokenizerError);
}

TEST(Tokenizer, UnknownPiecesAreCounted) {
  // No grammar word has a 'z' or a 'q'.
  EXPECT_GE(GrammarTokenizer().CountUnknown("push the zebra block"), 1);
  EXPECT_GE(GrammarTokenizer().CountUnknown("quiz"), 2);
}

TEST(Tokenizer, BytesRoundTripAndTrainingIsDeterministic) {
  const Tokenizer& tokenizer = GrammarTokenizer();
  const Tokenizer loaded = Tokenizer::FromBytes(tokenizer.bytes(), tokenizer.max_length());
  EXPECT_EQ(loaded.Ids("slide the green cube behind the yellow box"),
            tokenizer.Ids("slide the green cube behind the yellow box"));
  EXPECT_EQ(Tokenizer::Train(GrammarCorpus(), TokenizerConfig{}).bytes(), tokenizer.bytes());
  const std::string path = testing::TempDir() + "/tokenizer_test.model";
  tokenizer.Save(path);
  EXPECT_EQ(Tokenizer::Load(path, 24).bytes(), tokenizer.bytes());
}

TEST(Tokenizer, CorruptModelsAreRejected) {
  EXPECT_THROW(Tokenizer::FromBytes("not a model", 24), TokenizerError);
  const std::string& bytes = GrammarTokenizer().bytes();
  EXPECT_THROW(Tokenizer::FromBytes(bytes.substr(0, bytes.size() / 2), 24), TokenizerError);
  EXPECT_THROW(Tokenizer::Load(testing::TempDir() + "/missing.model", 24), TokenizerError);
}

TEST(TokenizerConfig, BadValuesAreNamed) {
  try {
    TokenizerConfigFromJson(nlohmann::json::parse(R"({"model_type": "bytes"})"));
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("tokenizer.model_type"), std::string::npos);
  }
  EXPECT_THROW(TokenizerConfigFromJson(nlohmann::json::parse(R"({"vocab": 3})")), ConfigError);
  EXPECT_EQ(TokenizerConfigFromJson(nlohmann::json::parse(R"({"vocab_size": 200})")).vocab_size, 200);
}

}  // namespace
}  // namespace higher
