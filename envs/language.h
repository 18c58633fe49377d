// The instruction language: a realizer turns goals into text, a parser turns any accepted
// phrasing back into the goal. docs/language.md lists the grammar and the phrasing split.
#pragma once

#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "base/text_util.h"  // NormalizeText: the form the parser reads
#include "envs/goal.h"

namespace higher {

// One way of saying a goal. Template 0 puts the verb first ("push the red block left of the
// blue block"); template 1 fronts the target phrase ("left of the blue block, push the red
// block") and is held out for evaluation; template 2 states the wanted state ("the red block
// should be left of the blue block"); template 3 has no verb ("the red block left of the blue
// block"). Some combinations of templates 0, 2 and 3 with a noun or verb are held out as well
// (kHeldoutCombination): each of their words and templates is trained in other combinations.
struct Phrasing {
  int template_id = 0;
  int verb = 0;        // template 0 and 1: push, move, slide, put, then place, shove, nudge, drag, bring;
                       // template 2: should be, must be, needs to be, is; template 3: 0
  int noun = 0;        // block, cube, box
  int paraphrase = 0;  // which wording of the relation / region preposition / "near"
};
// kParseOnly: no phrasing of the grammar's templates is in it; RealizeRandom draws a parse-only
// form (below) for it.
enum class PhrasingSplit { kTrain, kHeldout, kParseOnly, kHeldoutCombination };
PhrasingSplit SplitOf(const Phrasing& phrasing);
// Every phrasing of a goal kind (the same list for every goal of the kind).
std::vector<Phrasing> AllPhrasings(GoalKind kind);

std::string Realize(const Goal& goal, const Phrasing& phrasing);
// A phrasing drawn uniformly from the split.
std::string RealizeRandom(const Goal& goal, PhrasingSplit split, std::mt19937_64& rng);
// Parse-only forms: what the parser accepts from people beyond the realized phrasings, each a
// change to one verb-first training phrasing. The agent never trains on them; `higher eval
// --split parse-only` measures it on them.
// Politeness is not among them: the agent does not read it (ParseResult::reading).
enum class ParseOnlyForm {
  kArticleA,          // "push a red block left of a blue block"
  kNoNouns,           // "push red left of blue"
  kOne,               // "push the red one left of the blue one"
  kOtherNear,         // near: "beside", "by"
  kTableTail,         // region: "to the back-right corner of the table"
  kOtherPreposition,  // region: "on the left side", "at the back"
  kOtherVerb,         // "place the red block left of the blue block"
  kStatement,         // "the red block has to be left of the blue block" (modals training never says)
  kWish,              // "i want the red block left of the blue block", "make sure the red block is ..."
  kFiller,            // "push the red block over to the centre", "... so that it is near ..."
  kOtherRelation,     // relation: "on the left of", "at the back of"
  kOtherRegionName,   // region: "the top", "the lower left", "the far right", "the middle"
};
std::vector<ParseOnlyForm> ParseOnlyForms(GoalKind kind);
// `phrasing` must be a core phrasing: verb first with one of the four core verbs (its verb, noun
// and wording are used).
std::string RealizeParseOnly(const Goal& goal, const Phrasing& phrasing, ParseOnlyForm form);
// A core phrasing and a form of the goal's kind, drawn uniformly.
std::string RealizeParseOnlyRandom(const Goal& goal, std::mt19937_64& rng);

// The realized instruction (any goal, any phrasing) nearest to `text` in words: what to offer
// when `text` does not parse ("did you mean: ..."). "" for an empty text or one of more than 40
// words.
std::string ClosestInstruction(std::string_view text);

// The first training phrasing: the instruction that asks for the goal.
std::string Describe(const Goal& goal);
// The goal as a statement of fact: "the red block is left of the blue block".
std::string Statement(const Goal& goal);

// Why a text did not parse. word_index is 1-based (0: the text ended too early);
// column is the 0-based byte offset of that word in the input.
struct ParseError {
  std::string message;     // one line: position, word, what was expected, suggestion
  int word_index = 0;
  int column = 0;
  std::string word;        // the offending word, "" at the end of the text
  std::string expected;    // e.g. "a noun (block, cube, box)"
  std::string suggestion;  // the closest expected word, or ""
};

struct ParseResult {
  bool ok = false;
  Goal goal;         // when ok
  // When ok: what the agent is given: the words (NormalizeText's form) without the polite ones
  // ("please", "could you", "thanks"), which say nothing of the goal and would spend the
  // tokenizer's length on pieces the agent never trained on.
  std::string reading;
  // When ok: how an ambiguous word was read, one sentence each ("\"top\" is read as the back of
  // the table ..."), for the commands to say back.
  std::vector<std::string> notes;
  ParseError error;  // when not ok
};

// Case- and punctuation-tolerant; hyphens separate words ("front-left" = "front left").
ParseResult Parse(std::string_view text);

// The longest line an instruction file or the shell reads; a longer one is refused by its length
// unread. The grammar's longest command ("could you please push ... thank you") is under 120 bytes.
constexpr size_t kMaxInstructionLineBytes = 4096;

// The core phrasings of every goal (the verb-first order with the grammar's first four verbs):
// the corpus of `tokenizer train --from-grammar` and of every run's tokenizer. The wider
// training forms are read as its pieces, so the tokenizer, and the pretrained generator that
// shares it, stay those of the core language.
std::vector<std::string> GrammarCorpus();

// Every word the grammar knows, sorted.
std::vector<std::string> Vocabulary();

}  // namespace higher
