#include "envs/language.h"

#include <gtest/gtest.h>

#include <set>

#include "envs/oracle.h"

namespace higher {
namespace {

TEST(Language, EveryPhrasingOfEveryGoalParsesBack) {
  const std::vector<Goal> goals = AllGoals();
  ASSERT_EQ(goals.size(), 80u + 45u + 20u);
  for (const Goal& goal : goals) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
      const std::string text = Realize(goal, phrasing);
      const ParseResult parsed = Parse(text);
      ASSERT_TRUE(parsed.ok) << text << ": " << parsed.error.message;
      EXPECT_EQ(parsed.goal, goal) << text << " parsed as " << GoalKey(parsed.goal);
    }
  }
}

TEST(Language, PhrasingsAreDistinctAndSomeAreHeldOutPerKind) {
  for (int k = 0; k < kNumGoalKinds; ++k) {
    const GoalKind kind = static_cast<GoalKind>(k);
    Goal goal;
    for (const Goal& candidate : AllGoals()) {
      if (candidate.kind == kind) {
        goal = candidate;
        break;
      }
    }
    ASSERT_EQ(goal.kind, kind);
    std::set<std::string> texts;
    int train = 0, heldout = 0;
    for (const Phrasing& phrasing : AllPhrasings(kind)) {
      texts.insert(Realize(goal, phrasing));
      (SplitOf(phrasing) == PhrasingSplit::kTrain ? train : heldout)++;
    }
    EXPECT_EQ(texts.size(), AllPhrasings(kind).size()) << GoalKindName(kind);
    EXPECT_GT(train, 0);
    EXPECT_GT(heldout, 0);
  }
}

// The training language is wider than the core (verb first, four verbs: 36 phrasings a goal):
// more verbs, statements and verbless commands. Its held-out combinations put together words and
// templates that training has, in combinations training never has.
TEST(Language, HeldOutCombinationsAreMadeOfTrainedWordsAndTemplatesOnly) {
  const Goal goal = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);
  std::set<std::string> training_texts, training_words;
  std::set<std::pair<int, int>> trained_template_verbs;
  std::set<int> trained_nouns;
  int training = 0, combinations = 0;
  for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
    if (SplitOf(phrasing) != PhrasingSplit::kTrain) continue;
    ++training;
    const std::string text = NormalizeText(Realize(goal, phrasing));
    training_texts.insert(text);
    for (const TextWord& word : SplitWords(text)) training_words.insert(word.text);
    trained_nouns.insert(phrasing.noun);
    trained_template_verbs.insert({phrasing.template_id, phrasing.verb});
  }
  EXPECT_GE(training, 2 * 36);  // well beyond the core's 36
  std::set<int> held_templates;
  for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
    if (SplitOf(phrasing) != PhrasingSplit::kHeldoutCombination) continue;
    ++combinations;
    held_templates.insert(phrasing.template_id);
    const std::string text = NormalizeText(Realize(goal, phrasing));
    EXPECT_EQ(training_texts.count(text), 0u) << text;
    for (const TextWord& word : SplitWords(text)) EXPECT_EQ(training_words.count(word.text), 1u) << word.text << " in " << text;
    // Its template is trained with its verb (or modal), and its noun in other combinations, so
    // that only the combination is new.
    EXPECT_EQ(trained_template_verbs.count({phrasing.template_id, phrasing.verb}), 1u) << text;
    EXPECT_EQ(trained_nouns.count(phrasing.noun), 1u) << text;
    const ParseResult parsed = Parse(text);
    ASSERT_TRUE(parsed.ok) << text;
    EXPECT_EQ(parsed.goal, goal) << text;
  }
  EXPECT_GT(combinations, 0);
  EXPECT_EQ(held_templates, (std::set<int>{0, 2, 3}));
  // The tokenizer's corpus stays the core language: 36 phrasings of each of the 145 goals.
  EXPECT_EQ(GrammarCorpus().size(), 145u * 36u);
}

TEST(Language, RealizeRandomKeepsToItsSplit) {
  std::mt19937_64 rng(3);
  const Goal goal = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);
  std::set<std::string> heldout_texts;
  for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
    if (SplitOf(phrasing) == PhrasingSplit::kHeldout) heldout_texts.insert(Realize(goal, phrasing));
  }
  for (int i = 0; i < 200; ++i) {
    EXPECT_EQ(heldout_texts.count(RealizeRandom(goal, PhrasingSplit::kTrain, rng)), 0u);
    EXPECT_EQ(heldout_texts.count(RealizeRandom(goal, PhrasingSplit::kHeldout, rng)), 1u);
  }
}

TEST(Language, ParserToleratesCaseAndPunctuation) {
  const ParseResult parsed = Parse("  Push THE Red block, to the LEFT of the blue cube!!  ");
  ASSERT_TRUE(parsed.ok) << parsed.error.message;
  EXPECT_EQ(parsed.goal, Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue));
  const ParseResult region = Parse("move green box to the Front-Left corner.");
  ASSERT_TRUE(region.ok) << region.error.message;
  EXPECT_EQ(region.goal, Goal::MakeRegion(Color::kGreen, Region::kFrontLeftCorner));
  EXPECT_EQ(Parse("slide the yellow cube into the center").goal,
            Goal::MakeRegion(Color::kYellow, Region::kCentre));
}

TEST(Language, AmbiguousPrefixesResolveByBacktracking) {
  // "to the left ..." is a region ("left side") or a relation ("left of") only at its end.
  EXPECT_EQ(Parse("push the red block to the left side").goal,
            Goal::MakeRegion(Color::kRed, Region::kLeftSide));
  EXPECT_EQ(Parse("push the red block to the left of the blue block").goal,
            Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue));
  EXPECT_EQ(Parse("push the red block in front of the blue block").goal,
            Goal::MakeRelation(Color::kRed, Relation::kInFrontOf, Color::kBlue));
  EXPECT_EQ(Parse("push the red block in the front").goal,
            Goal::MakeRegion(Color::kRed, Region::kFront));
}

TEST(Language, MisspeltWordIsNamedWithPositionAndSuggestion) {
  const ParseResult parsed = Parse("push the red blok left of the blue block");
  ASSERT_FALSE(parsed.ok);
  EXPECT_EQ(parsed.error.word_index, 4);
  EXPECT_EQ(parsed.error.column, 13);
  EXPECT_EQ(parsed.error.word, "blok");
  EXPECT_EQ(parsed.error.suggestion, "block");
  EXPECT_NE(parsed.error.message.find("expected a noun"), std::string::npos) << parsed.error.message;
  EXPECT_NE(parsed.error.message.find("did you mean \"block\""), std::string::npos);
}

TEST(Language, UnknownColourSuggestsTheClosest) {
  const ParseResult parsed = Parse("push the rde block near the blue block");
  ASSERT_FALSE(parsed.ok);
  EXPECT_EQ(parsed.error.word_index, 3);
  EXPECT_EQ(parsed.error.suggestion, "red");
  EXPECT_NE(parsed.error.expected.find("a colour"), std::string::npos);
}

TEST(Language, TruncatedTextSaysWhatWasExpectedAtTheEnd) {
  const ParseResult parsed = Parse("push the red block left of the");
  ASSERT_FALSE(parsed.ok);
  EXPECT_EQ(parsed.error.word_index, 0);
  EXPECT_NE(parsed.error.message.find("ends after word 7"), std::string::npos) << parsed.error.message;
  EXPECT_NE(parsed.error.expected.find("a colour"), std::string::npos);
}

TEST(Language, ExtraWordsAndEmptyTextAreRejected) {
  const ParseResult extra = Parse("push the red block near the blue block now");
  ASSERT_FALSE(extra.ok);
  EXPECT_EQ(extra.error.word_index, 9);
  EXPECT_NE(extra.error.expected.find("end of the instruction"), std::string::npos);
  const ParseResult empty = Parse(" ?! ");
  ASSERT_FALSE(empty.ok);
  EXPECT_NE(empty.error.message.find("empty instruction"), std::string::npos);
}

TEST(Language, SameBlockTwiceIsAnError) {
  const ParseResult parsed = Parse("push the red block left of the red block");
  ASSERT_FALSE(parsed.ok);
  EXPECT_EQ(parsed.error.word_index, 8);
  EXPECT_NE(parsed.error.message.find("itself"), std::string::npos);
}

TEST(Language, NonAsciiBytesAreReportedNotDropped) {
  const ParseResult parsed = Parse("push the r\xc3\xa9" "d block near the blue block");
  ASSERT_FALSE(parsed.ok);
  EXPECT_EQ(parsed.error.word_index, 3);
  const ParseResult binary = Parse(std::string("push\0\xff\x01 the", 10));
  EXPECT_FALSE(binary.ok);
}

TEST(Language, NormalizeTextMatchesWhatTheParserReads) {
  EXPECT_EQ(NormalizeText("  Move the RED cube, into the front-left corner! "),
            "move the red cube into the front left corner");
  const std::vector<std::string> vocabulary = Vocabulary();
  for (const char* word : {"push", "slide", "cube", "purple", "behind", "corner", "centre"}) {
    EXPECT_TRUE(std::binary_search(vocabulary.begin(), vocabulary.end(), word)) << word;
  }
}

TEST(Language, StatementsReadAsFacts) {
  EXPECT_EQ(Statement(Goal::MakeRelation(Color::kRed, Relation::kBehind, Color::kBlue)),
            "the red block is behind the blue block");
  EXPECT_EQ(Statement(Goal::MakeRegion(Color::kGreen, Region::kCentre)),
            "the green block is in the centre");
  EXPECT_EQ(Statement(Goal::MakeRegion(Color::kGreen, Region::kLeftSide)),
            "the green block is on the left side");
}

TEST(Language, AcceptsWhatPeopleWriteAboutTheTable) {
  const Goal red_left_of_blue = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);
  const std::vector<std::pair<std::string, Goal>> cases = {
      {"push the blue block to the back-right corner of the table", Goal::MakeRegion(Color::kBlue, Region::kBackRightCorner)},
      {"move the yellow cube into the middle of the board", Goal::MakeRegion(Color::kYellow, Region::kCentre)},
      {"put the purple box on the right side of the table", Goal::MakeRegion(Color::kPurple, Region::kRightSide)},
      {"slide the green block to the centre of the table", Goal::MakeRegion(Color::kGreen, Region::kCentre)},
      {"push the red block at the back", Goal::MakeRegion(Color::kRed, Region::kBack)},
      {"push red left of blue", red_left_of_blue},
      {"push the blue one behind the red one", Goal::MakeRelation(Color::kBlue, Relation::kBehind, Color::kRed)},
      {"push a red block left of a blue block", red_left_of_blue},
      {"please push the red block left of the blue block", red_left_of_blue},
      {"could you please push the red block left of the blue block?", red_left_of_blue},
      {"push the red block left of the blue block, thank you", red_left_of_blue},
      {"push the red block left of the blue block please", red_left_of_blue},
      {"to the left of the blue block, please push the red block", red_left_of_blue},
      {"push the red block beside the blue block", Goal::MakeNear(Color::kRed, Color::kBlue)},
      {"move the red cube next to the blue cube", Goal::MakeNear(Color::kRed, Color::kBlue)},
      {"push the red block by the blue block, thanks", Goal::MakeNear(Color::kRed, Color::kBlue)},
      // A relation's wording still reads as the relation when a block follows it.
      {"push the red block on the left side of the blue block", red_left_of_blue},
  };
  for (const auto& [text, goal] : cases) {
    const ParseResult parsed = Parse(text);
    ASSERT_TRUE(parsed.ok) << text << ": " << parsed.error.message;
    EXPECT_EQ(parsed.goal, goal) << text;
  }
}

// Each form people use beyond the grammar's training phrasings reads as the same goal as its
// training phrasing: other verbs, statements of the wanted state, no verb, "on the left of",
// top-down region words, fillers (docs/language.md's table).
TEST(Language, EveryKindOfEverydayCommandReadsAsItsTrainingPhrasing) {
  const Goal red_left_of_blue = Goal::MakeRelation(Color::kRed, Relation::kLeftOf, Color::kBlue);
  const Goal red_behind_blue = Goal::MakeRelation(Color::kRed, Relation::kBehind, Color::kBlue);
  const Goal red_near_blue = Goal::MakeNear(Color::kRed, Color::kBlue);
  auto region = [](Region r) { return Goal::MakeRegion(Color::kRed, r); };
  const std::vector<std::pair<std::string, Goal>> cases = {
      // Verbs.
      {"place the red block left of the blue block", red_left_of_blue},
      {"bring the red block left of the blue block", red_left_of_blue},
      {"shove the red block left of the blue block", red_left_of_blue},
      {"get the red block left of the blue block", red_left_of_blue},
      {"nudge the red block left of the blue block", red_left_of_blue},
      {"drag the red block left of the blue block", red_left_of_blue},
      {"shift the red cube to the centre", region(Region::kCentre)},
      {"take the red block to the back", region(Region::kBack)},
      // Statements of the wanted state, and no verb at all.
      {"the red block should be left of the blue block", red_left_of_blue},
      {"The red block must be behind the blue block.", red_behind_blue},
      {"the red block needs to be near the blue block", red_near_blue},
      {"i want the red block to be in the centre", region(Region::kCentre)},
      {"make sure the red block is near the blue block", red_near_blue},
      {"the red block is left of the blue block", red_left_of_blue},
      {"red block left of blue block", red_left_of_blue},
      {"red behind blue", red_behind_blue},
      {"the red block in the back-left corner", region(Region::kBackLeftCorner)},
      // Wordings of relations and near.
      {"push the red block on the left of the blue block", red_left_of_blue},
      {"move the red block to the back of the blue block", red_behind_blue},
      {"put the red block alongside the blue block", red_near_blue},
      // Regions from a top-down view, and without "corner".
      {"push the red block to the top", region(Region::kBack)},
      {"push the red block to the upper side of the table", region(Region::kBack)},
      {"push the red block to the bottom", region(Region::kFront)},
      {"push the red block to the far left", region(Region::kLeftSide)},
      {"push the red block to the left", region(Region::kLeftSide)},
      {"push the red block to the back right", region(Region::kBackRightCorner)},
      {"push the red block into the top left corner", region(Region::kBackLeftCorner)},
      {"push the red block to the lower right", region(Region::kFrontRightCorner)},
      {"push the red block to the right-hand side", region(Region::kRightSide)},
      // Fillers between the block and where it goes.
      {"push the red block over to the left of the blue block", red_left_of_blue},
      {"slide the red block all the way to the right side", region(Region::kRightSide)},
      {"move the red block so that it is near the blue block", red_near_blue},
      {"move the red block so it's behind the blue block", red_behind_blue},
      {"could you please slide the red block over to the left of the blue block, thank you", red_left_of_blue},
  };
  for (const auto& [text, goal] : cases) {
    const ParseResult parsed = Parse(text);
    ASSERT_TRUE(parsed.ok) << text << ": " << parsed.error.message;
    EXPECT_EQ(parsed.goal, goal) << text;
  }
  // "The red block should be left of the blue block" is the goal of "push the red block left of the blue block".
  EXPECT_EQ(Parse("the red block should be left of the blue block").goal,
            Parse("push the red block left of the blue block").goal);
}

// A word whose reading is a choice is said back; others add nothing.
TEST(Language, AnAmbiguousRegionWordIsSaidBackWithItsReading) {
  const ParseResult top = Parse("push the red block to the top");
  ASSERT_TRUE(top.ok);
  ASSERT_EQ(top.notes.size(), 1u);
  EXPECT_NE(top.notes[0].find("\"top\" is read as the back of the table"), std::string::npos) << top.notes[0];
  const ParseResult lower = Parse("push the red block to the lower left corner");
  ASSERT_EQ(lower.notes.size(), 1u);
  EXPECT_NE(lower.notes[0].find("front"), std::string::npos);
  EXPECT_EQ(Parse("push the red block to the left").notes.size(), 1u);
  EXPECT_TRUE(Parse("push the red block to the far left").notes.empty());
  EXPECT_TRUE(Parse("push the red block to the back-right corner").notes.empty());
}

// What the language does not have is refused with the parser's error, never read as something
// else: a negation is not dropped to leave "left of", two goals are not one, "on top of" is not
// the back of the table, an unknown verb is not taken for a known one.
TEST(Language, NegationsTwoGoalsAndUnknownWordsAreRefused) {
  const ParseResult negated = Parse("push the red block not left of the blue block");
  ASSERT_FALSE(negated.ok);
  EXPECT_EQ(negated.error.word, "not");
  EXPECT_NE(negated.error.message.find("a negation is not a goal"), std::string::npos) << negated.error.message;
  EXPECT_FALSE(Parse("don't push the red block left of the blue block").ok);
  EXPECT_FALSE(Parse("the red block should not be left of the blue block").ok);

  const ParseResult two = Parse("push the red block left of the blue block and the green block near the yellow block");
  ASSERT_FALSE(two.ok);
  EXPECT_EQ(two.error.word, "and");
  EXPECT_NE(two.error.message.find("one goal per command"), std::string::npos) << two.error.message;
  EXPECT_FALSE(Parse("push the red block left of the blue block then push the green block to the centre").ok);

  const ParseResult stacked = Parse("put the red block on top of the blue block");
  ASSERT_FALSE(stacked.ok);
  EXPECT_EQ(stacked.error.word, "top");
  EXPECT_FALSE(Parse("put the red block on top").ok);

  for (const char* text : {"hurl the red block left of the blue block", "push the red block left of the blue thing",
                           "push the red block leftwards of the blue block", "the red block could be left of the blue block"}) {
    const ParseResult parsed = Parse(text);
    EXPECT_FALSE(parsed.ok) << text;
    EXPECT_FALSE(parsed.error.word.empty()) << text << ": " << parsed.error.message;
  }
}

TEST(Language, TheAgentReadsTheCommandWithoutItsPoliteness) {
  EXPECT_EQ(Parse("Could you please push the red block left of the blue block, thanks!").reading,
            "push the red block left of the blue block");
  EXPECT_EQ(Parse("to the left of the blue block, please push the red block").reading,
            "to the left of the blue block push the red block");
  EXPECT_EQ(Parse("push the red one to the centre of the table please").reading, "push the red one to the centre of the table");
  // "please" is dropped only where politeness stands, never a word the goal needs.
  EXPECT_EQ(Parse("push a red block near a blue block").reading, "push a red block near a blue block");
}

TEST(Language, ParseOnlyFormsParseBackAndAreNeverRealized) {
  std::set<std::string> realized;
  for (const Goal& goal : AllGoals()) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) realized.insert(NormalizeText(Realize(goal, phrasing)));
  }
  int forms = 0;
  for (const Goal& goal : AllGoals()) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
      if (SplitOf(phrasing) != PhrasingSplit::kTrain || phrasing.template_id != 0 || phrasing.verb >= 4) continue;
      for (const ParseOnlyForm form : ParseOnlyForms(goal.kind)) {
        const std::string text = RealizeParseOnly(goal, phrasing, form);
        const ParseResult parsed = Parse(text);
        ASSERT_TRUE(parsed.ok) << text << ": " << parsed.error.message;
        EXPECT_EQ(parsed.goal, goal) << text;
        EXPECT_EQ(realized.count(NormalizeText(text)), 0u) << text << " is a realized phrasing";
        ++forms;
      }
    }
  }
  EXPECT_GT(forms, 1000);
}

TEST(Language, ClosestInstructionMendsTheWholeCommand) {
  EXPECT_EQ(ClosestInstruction("push the red blok lft of the blue block"), "push the red block left of the blue block");
  EXPECT_EQ(ClosestInstruction("hurl the red block left of the blue block"), "push the red block left of the blue block");
  // Whatever it offers is an instruction the parser takes.
  const ParseResult offered = Parse(ClosestInstruction("push the red block towards the blue block"));
  ASSERT_TRUE(offered.ok);
  EXPECT_EQ(offered.goal.subject, Color::kRed);
  EXPECT_EQ(offered.goal.reference, Color::kBlue);
}

}  // namespace
}  // namespace higher
