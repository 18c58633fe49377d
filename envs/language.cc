#include "envs/language.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <limits>
#include <map>
#include <set>

#include "base/text_util.h"
#include "envs/oracle.h"  // AllGoals, for the grammar corpus

namespace higher {
namespace {

// Word lists. Realizers use the first wording of each entry; parsers accept all of them.
// The grammar's verbs: the first four are the core language (the tokenizer's corpus), the
// others trained as well.
const std::vector<std::string> kVerbs = {"push", "move", "slide", "put", "place", "shove", "nudge", "drag", "bring"};
constexpr int kCoreVerbs = 4;
// Template 2's modals: "the red block should be left of the blue block".
const std::vector<std::string> kStatementModals = {"should be", "must be", "needs to be", "is"};
const std::vector<std::string> kNouns = {"block", "cube", "box"};
const std::vector<std::string> kRelationPhrases[kNumRelations] = {
    {"left of", "to the left of", "on the left side of"},
    {"right of", "to the right of", "on the right side of"},
    {"in front of", "to the front of", "on the front side of"},
    {"behind", "in back of", "on the back side of"}};
const std::vector<std::string> kNearPhrases = {"near", "next to", "close to"};
const std::vector<std::string> kRegionPrepositions = {"to", "into", "in"};
// Accepted spellings of each region name beyond RegionName(region) itself.
const std::vector<std::string> kRegionAlternatives[kNumRegions] = {
    {}, {}, {}, {}, {"center", "middle"}, {}, {}, {}, {}};
// Parse-only words: accepted from people, never realized, so the agent has not trained on them
// (docs/language.md lists them; `higher eval --split parse-only` measures them).
const std::vector<std::string> kArticles = {"the", "a"};
const std::string kOmittedNoun = "one";  // "the red one"
// Other verbs for moving a block (a hand-kept list: docs/language.md says why not WordNet's).
const std::vector<std::string> kParseOnlyVerbs = {"get", "shift", "set", "position", "carry", "take"};
const std::vector<std::string> kParseOnlyRelationPhrases[kNumRelations] = {
    {"on the left of", "to the left side of", "on the left hand side of", "to the left hand side of"},
    {"on the right of", "to the right side of", "on the right hand side of", "to the right hand side of"},
    {"at the front of"},
    {"at the back of", "to the back of"}};
const std::vector<std::string> kParseOnlyNearPhrases = {"beside", "by", "alongside", "near to", "close by", "closer to", "to"};
const std::vector<std::string> kParseOnlyRegionPrepositions = {"on", "at", "towards", "toward"};
// Region words from a top-down view and other everyday names (the back is "top", the front
// "bottom": the table seen from above, as in the renders). Each reading of an ambiguous word is
// said back to the user (ParseResult::notes).
const std::vector<std::string> kParseOnlyRegionNames[kNumRegions] = {
    {"front left", "left front corner", "bottom left corner", "bottom left", "lower left corner", "lower left"},
    {"bottom", "bottom side", "bottom edge", "lower side", "front side", "front edge", "bottom middle", "front middle"},
    {"front right", "right front corner", "bottom right corner", "bottom right", "lower right corner", "lower right"},
    {"left", "far left", "left edge", "left hand side", "far left side", "middle left"},
    {},
    {"right", "far right", "right edge", "right hand side", "far right side", "middle right"},
    {"back left", "left back corner", "top left corner", "top left", "upper left corner", "upper left", "rear left"},
    {"top", "top side", "top edge", "upper side", "back side", "back edge", "top middle", "back middle", "rear", "rear side"},
    {"back right", "right back corner", "top right corner", "top right", "upper right corner", "upper right", "rear right"}};
// Words between the block and where it goes: "push the red block over to the centre", "move the
// red block so that it is near the blue block".
const std::vector<std::string> kFillers = {"over",         "all the way",      "so that it is", "so it is",
                                           "so that it s", "so it s",          "until it is",   "so that it ends up",
                                           "so it ends up", "so that it sits", "up",           "down",
                                           "to be",        "so as to be"};
// Words that sharpen a relation or "near" without changing it: "just left of", "right next to".
const std::vector<std::string> kHedges = {"just", "right", "directly", "slightly", "immediately"};
// A statement of the wanted state: "the red block should be left of the blue block", "i want
// the red block near the blue block", or no verb at all: "red block left of blue block".
const std::vector<std::string> kWishes = {"i want", "i would like", "i d like", "make sure", "make sure that",
                                          "ensure", "ensure that", "see that", "make it so that", "make"};
const std::vector<std::string> kModals = {"should be",     "must be",     "needs to be", "has to be", "is to be",
                                          "ought to be",   "to be",       "be",          "is",        "should end up",
                                          "must end up",   "ends up",     "to end up",   "goes",      "should go",
                                          "must go",       "needs to go", "has to go",   "to go"};
// After a region: "the back-right corner of the table".
const std::vector<std::string> kRegionTails = {"of the table", "of the board", "on the table", "on the board"};
const std::vector<std::string> kPoliteOpenings = {"please",   "could you please", "can you please", "would you please",
                                                  "could you", "can you",         "would you"};
const std::vector<std::string> kPoliteEndings = {"please", "thanks", "thank you"};
constexpr int kNumTemplates = 4;
constexpr int kHeldoutTemplate = 1, kStatementTemplate = 2, kVerblessTemplate = 3;
constexpr int kBox = 2, kCube = 1;

// The grammar's slots, and the templates per goal kind: the realizer's two word orders, then
// the parser's statement form (which has no verb, and may have no modal either).
// Optional slots (kThe, kNoun, kFiller, kHedge, kRegionTail, kPolite, kThanks, kWish, kModal) may be left out.
enum Slot { kVerb, kThe, kSubject, kReference, kNoun, kRelationPhrase, kNearPhrase,
            kRegionPreposition, kRegionName, kRegionTail, kPolite, kThanks, kFiller, kWish, kModal, kHedge, kNumSlots };
constexpr int kNumParseTemplates = 3;  // verb first, fronted, and the statement (templates 2 and 3)
const std::vector<Slot> kTemplates[kNumGoalKinds][kNumParseTemplates] = {
    {{kPolite, kVerb, kThe, kSubject, kNoun, kFiller, kHedge, kRelationPhrase, kThe, kReference, kNoun, kThanks},
     {kPolite, kRelationPhrase, kThe, kReference, kNoun, kPolite, kVerb, kThe, kSubject, kNoun, kThanks},
     {kPolite, kWish, kThe, kSubject, kNoun, kModal, kHedge, kRelationPhrase, kThe, kReference, kNoun, kThanks}},
    {{kPolite, kVerb, kThe, kSubject, kNoun, kFiller, kRegionPreposition, kThe, kRegionName, kRegionTail, kThanks},
     {kPolite, kRegionPreposition, kThe, kRegionName, kRegionTail, kPolite, kVerb, kThe, kSubject, kNoun, kThanks},
     {kPolite, kWish, kThe, kSubject, kNoun, kModal, kRegionPreposition, kThe, kRegionName, kRegionTail, kThanks}},
    {{kPolite, kVerb, kThe, kSubject, kNoun, kFiller, kHedge, kNearPhrase, kThe, kReference, kNoun, kThanks},
     {kPolite, kNearPhrase, kThe, kReference, kNoun, kPolite, kVerb, kThe, kSubject, kNoun, kThanks},
     {kPolite, kWish, kThe, kSubject, kNoun, kModal, kHedge, kNearPhrase, kThe, kReference, kNoun, kThanks}}};
// Words whose reading is a choice, said back with the goal (ParseResult::notes).
const std::map<std::string, std::string> kReadingNotes = {
    {"top", "\"top\" is read as the back of the table (the table seen from above, as in the renders)"},
    {"upper", "\"upper\" is read as the back of the table (the table seen from above, as in the renders)"},
    {"bottom", "\"bottom\" is read as the front of the table (the table seen from above, as in the renders)"},
    {"lower", "\"lower\" is read as the front of the table (the table seen from above, as in the renders)"},
    {"left", "\"left\" alone is read as the left side of the table"},
    {"right", "\"right\" alone is read as the right side of the table"},
    {"rear", "\"rear\" is read as the back of the table"}};

using Word = TextWord;

// What a complete command expects next: nothing (a word there could be a second goal).
constexpr char kEndOfInstruction[] = "the end of the instruction";

std::vector<std::string> SplitSpaces(const std::string& phrase) {
  std::vector<std::string> words;
  for (const Word& word : SplitWords(phrase)) words.push_back(word.text);
  return words;
}

// One way to fill a slot: its words and the value it stands for.
struct Alternative {
  std::vector<std::string> words;
  int value;
};
struct Category {
  std::string label;  // for error messages: "a noun"
  std::vector<Alternative> alternatives;
  bool optional = false;
  // Politeness and "of the table": a wrong word there is reported as what the next slot expected.
  bool quiet = false;
};

std::array<Category, kNumSlots> BuildCategories() {
  std::array<Category, kNumSlots> categories;
  auto add_list = [](Category* category, const std::vector<std::string>& phrases, int value) {
    for (const std::string& phrase : phrases) category->alternatives.push_back({SplitSpaces(phrase), value});
  };
  categories[kVerb].label = "a verb";
  for (size_t i = 0; i < kVerbs.size(); ++i) add_list(&categories[kVerb], {kVerbs[i]}, i);
  add_list(&categories[kVerb], kParseOnlyVerbs, 0);
  categories[kThe] = {"\"the\"", {}, true};
  add_list(&categories[kThe], kArticles, 0);
  categories[kSubject].label = "a colour";
  for (int c = 0; c < kNumColors; ++c) {
    add_list(&categories[kSubject], {ColorName(static_cast<Color>(c))}, c);
  }
  categories[kReference] = categories[kSubject];
  categories[kNoun].label = "a noun";
  for (size_t i = 0; i < kNouns.size(); ++i) add_list(&categories[kNoun], {kNouns[i]}, i);
  add_list(&categories[kNoun], {kOmittedNoun}, 0);
  categories[kNoun].optional = true;
  categories[kRelationPhrase].label = "a relation (left of, right of, in front of, behind)";
  for (int r = 0; r < kNumRelations; ++r) add_list(&categories[kRelationPhrase], kRelationPhrases[r], r);
  for (int r = 0; r < kNumRelations; ++r) add_list(&categories[kRelationPhrase], kParseOnlyRelationPhrases[r], r);
  categories[kNearPhrase].label = "\"near\"";
  add_list(&categories[kNearPhrase], kNearPhrases, 0);
  add_list(&categories[kNearPhrase], kParseOnlyNearPhrases, 0);
  categories[kRegionPreposition].label = "\"to\", \"into\" or \"in\"";
  add_list(&categories[kRegionPreposition], kRegionPrepositions, 0);
  add_list(&categories[kRegionPreposition], kParseOnlyRegionPrepositions, 0);
  categories[kRegionName].label = "a region (a corner, a side, front, back or centre)";
  for (int r = 0; r < kNumRegions; ++r) {
    add_list(&categories[kRegionName], {RegionName(static_cast<Region>(r))}, r);
    add_list(&categories[kRegionName], kRegionAlternatives[r], r);
  }
  // The parse-only names after the grammar's (the parser backtracks, so "back right" is found
  // after "back" fails).
  for (int r = 0; r < kNumRegions; ++r) add_list(&categories[kRegionName], kParseOnlyRegionNames[r], r);
  // Optional words that say nothing of the goal: a wrong word there is reported as what the
  // next slot expected.
  auto quiet = [&](Slot slot, const std::string& label, const std::vector<std::string>& phrases) {
    categories[slot] = {label, {}, true, true};
    add_list(&categories[slot], phrases, 0);
  };
  quiet(kRegionTail, "\"of the table\"", kRegionTails);
  quiet(kPolite, "\"please\"", kPoliteOpenings);
  quiet(kThanks, "\"please\" or \"thanks\"", kPoliteEndings);
  quiet(kFiller, "\"over\"", kFillers);
  quiet(kWish, "\"i want\"", kWishes);
  quiet(kModal, "\"should be\"", kModals);
  quiet(kHedge, "\"just\"", kHedges);
  return categories;
}

const std::array<Category, kNumSlots>& Categories() {
  static const std::array<Category, kNumSlots> categories = BuildCategories();
  return categories;
}

// Backtracking match of one template, remembering the farthest point any attempt reached
// and what would have let it go on there (that is where the error is reported). At one point,
// what a path expected that left out fewer optional words wins: "push the red blok" is told
// "a noun", not also every word that could follow a colour.
class Matcher {
 public:
  explicit Matcher(const std::vector<Word>& words) : words_(words) {}

  bool Match(const std::vector<Slot>& slots) {
    chosen_.fill(nullptr);
    return MatchFrom(slots, 0, 0);
  }
  int value(Slot slot) const { return values_[slot]; }
  int position(Slot slot) const { return positions_[slot]; }
  // The words that filled a slot on the match; null when the slot was left out.
  const std::vector<std::string>* words(Slot slot) const { return chosen_[slot]; }

  // On a match: the (first word, count) of each polite phrase, which the agent does not read.
  std::vector<std::pair<size_t, size_t>> polite_words;
  size_t fail_position = 0;
  std::vector<std::string> expected_labels;
  std::vector<std::string> expected_words;

 private:
  bool MatchFrom(const std::vector<Slot>& slots, size_t slot_index, size_t pos) {
    if (slot_index == slots.size()) {
      if (pos == words_.size()) return true;
      Fail(pos, kEndOfInstruction, "");
      return false;
    }
    const Slot slot = slots[slot_index];
    const Category& category = Categories()[slot];
    for (const Alternative& alternative : category.alternatives) {
      size_t k = 0;
      while (k < alternative.words.size() && pos + k < words_.size() &&
             words_[pos + k].text == alternative.words[k]) {
        ++k;
      }
      if (k < alternative.words.size()) {
        if (!category.quiet) Fail(pos + k, category.label, alternative.words[k]);
        continue;
      }
      values_[slot] = alternative.value;
      positions_[slot] = static_cast<int>(pos);
      chosen_[slot] = &alternative.words;
      const bool polite = slot == kPolite || slot == kThanks;
      if (polite) polite_words.emplace_back(pos, k);
      if (MatchFrom(slots, slot_index + 1, pos + k)) return true;
      if (polite) polite_words.pop_back();
    }
    if (!category.optional) return false;
    const int skipped = category.quiet ? 0 : 1;
    skips_ += skipped;
    chosen_[slot] = nullptr;
    const bool matched = MatchFrom(slots, slot_index + 1, pos);
    skips_ -= skipped;
    return matched;
  }

  void Fail(size_t pos, const std::string& label, const std::string& word) {
    if (pos < fail_position || (pos == fail_position && skips_ > fail_skips_)) return;
    if (pos > fail_position || skips_ < fail_skips_) {
      fail_position = pos;
      fail_skips_ = skips_;
      expected_labels.clear();
      expected_words.clear();
    }
    auto add = [](std::vector<std::string>* list, const std::string& item) {
      if (!item.empty() && std::find(list->begin(), list->end(), item) == list->end()) {
        list->push_back(item);
      }
    };
    add(&expected_labels, label);
    add(&expected_words, word);
  }

  const std::vector<Word>& words_;
  int skips_ = 0;       // optional words the current path left out
  int fail_skips_ = std::numeric_limits<int>::max();  // and those of the path that reported at fail_position
  std::array<int, kNumSlots> values_{};
  std::array<int, kNumSlots> positions_{};
  std::array<const std::vector<std::string>*, kNumSlots> chosen_{};
};

// What the user is told of how an ambiguous region word was read: "top" as the back.
std::vector<std::string> ReadingNotes(const std::vector<std::string>* region_words) {
  std::vector<std::string> notes;
  if (region_words == nullptr) return notes;
  for (const std::string& word : *region_words) {
    const bool alone = region_words->size() == 1;
    const auto note = kReadingNotes.find(word);
    if (note != kReadingNotes.end() && (alone || (word != "left" && word != "right"))) notes.push_back(note->second);
  }
  return notes;
}

// Why a word that stops the parse is not a goal here, where that is more than "expected ...":
// a negation is never dropped to leave its opposite, and a command holds one goal.
std::string WhyNotAGoal(const std::string& word, bool could_end) {
  static const std::set<std::string> negations = {"not", "never", "dont", "don", "without", "except", "nor"};
  static const std::set<std::string> joins = {"and", "then", "also", "after", "while"};
  if (negations.count(word)) return "; a negation is not a goal this world has: say where the block should be";
  if (could_end && joins.count(word)) return "; one goal per command: give the second on its own";
  return "";
}

ParseResult Failure(const std::vector<Word>& words, size_t position, std::string expected,
                    const std::vector<std::string>& candidates) {
  ParseResult result;
  ParseError& error = result.error;
  error.expected = std::move(expected);
  if (position < words.size()) {
    error.word_index = static_cast<int>(position) + 1;
    error.column = words[position].column;
    error.word = words[position].text;
    error.suggestion = ClosestWord(error.word, candidates);
    error.message = "word " + std::to_string(error.word_index) + " " + Quoted(error.word) +
                    " (column " + std::to_string(error.column + 1) + "): expected " +
                    error.expected;
    if (!error.suggestion.empty()) error.message += "; did you mean \"" + error.suggestion + "\"?";
  } else if (words.empty()) {
    error.message = "empty instruction: expected " + error.expected;
  } else {
    error.column = words.back().column + static_cast<int>(words.back().text.size());
    error.message = "the instruction ends after word " + std::to_string(words.size()) + " " +
                    Quoted(words.back().text) + ": expected " + error.expected;
  }
  return result;
}

// A side is "on the left side"; the other regions are "in" (or "at") theirs.
bool IsSide(Region region) { return region == Region::kLeftSide || region == Region::kRightSide; }

std::string NounPhrase(Color color, const Phrasing& phrasing) {
  return std::string("the ") + ColorName(color) + " " + kNouns[phrasing.noun];
}

// The target phrase of a goal: "left of the blue block", "to the centre", "near the blue box".
std::string TargetPhrase(const Goal& goal, const Phrasing& phrasing) {
  switch (goal.kind) {
    case GoalKind::kRelation:
      return kRelationPhrases[static_cast<int>(goal.relation)][phrasing.paraphrase] + " " +
             NounPhrase(goal.reference, phrasing);
    case GoalKind::kRegion:
      return kRegionPrepositions[phrasing.paraphrase] + " the " + RegionName(goal.region);
    case GoalKind::kNear:
      return kNearPhrases[phrasing.paraphrase] + " " + NounPhrase(goal.reference, phrasing);
  }
  return "";
}

}  // namespace

PhrasingSplit SplitOf(const Phrasing& phrasing) {
  if (phrasing.template_id == kHeldoutTemplate) return PhrasingSplit::kHeldout;
  // Combinations held out: statements with "box", verbless commands with "cube", and the verbs
  // beyond the core with "box". Each word and each template is trained in other combinations.
  const bool statement_box = phrasing.template_id == kStatementTemplate && phrasing.noun == kBox;
  const bool verbless_cube = phrasing.template_id == kVerblessTemplate && phrasing.noun == kCube;
  const bool wider_verb_box = phrasing.template_id == 0 && phrasing.verb >= kCoreVerbs && phrasing.noun == kBox;
  return statement_box || verbless_cube || wider_verb_box ? PhrasingSplit::kHeldoutCombination : PhrasingSplit::kTrain;
}

std::vector<Phrasing> AllPhrasings(GoalKind kind) {
  const size_t paraphrases = kind == GoalKind::kRelation ? kRelationPhrases[0].size()
                             : kind == GoalKind::kRegion ? kRegionPrepositions.size()
                                                         : kNearPhrases.size();
  // In the order of the core language first (template 0 with the core verbs), as before the
  // wider forms came, then the rest.
  std::vector<Phrasing> phrasings;
  for (int t = 0; t < kNumTemplates; ++t) {
    const size_t verbs = t == 0 ? kVerbs.size() : t == kHeldoutTemplate ? kCoreVerbs
                       : t == kStatementTemplate ? kStatementModals.size() : 1;
    for (size_t v = 0; v < verbs; ++v) {
      for (size_t n = 0; n < kNouns.size(); ++n) {
        for (size_t p = 0; p < paraphrases; ++p) {
          phrasings.push_back({t, static_cast<int>(v), static_cast<int>(n), static_cast<int>(p)});
        }
      }
    }
  }
  return phrasings;
}

std::string Realize(const Goal& goal, const Phrasing& phrasing) {
  const std::string subject = NounPhrase(goal.subject, phrasing);
  if (phrasing.template_id == kStatementTemplate || phrasing.template_id == kVerblessTemplate) {
    // Where the block is, not where it goes to: "in the centre", "on the left side" (then "at",
    // then the other of "in" and "on").
    std::string target = TargetPhrase(goal, phrasing);
    if (goal.kind == GoalKind::kRegion) {
      const bool side = IsSide(goal.region);
      const char* prepositions[] = {side ? "on" : "in", "at", side ? "in" : "on"};
      target = std::string(prepositions[phrasing.paraphrase]) + " the " + RegionName(goal.region);
    }
    if (phrasing.template_id == kVerblessTemplate) return subject + " " + target;
    return subject + " " + kStatementModals[phrasing.verb] + " " + target;
  }
  const std::string action = kVerbs[phrasing.verb] + " " + subject;
  const std::string target = TargetPhrase(goal, phrasing);
  if (phrasing.template_id == kHeldoutTemplate) return target + ", " + action;
  return action + " " + target;
}

namespace {

// The phrasings of a goal kind in one of the template splits, in AllPhrasings' order.
std::vector<Phrasing> PhrasingsIn(GoalKind kind, PhrasingSplit split) {
  std::vector<Phrasing> phrasings;
  for (const Phrasing& phrasing : AllPhrasings(kind)) {
    if (SplitOf(phrasing) == split) phrasings.push_back(phrasing);
  }
  return phrasings;
}

// Every realization of every goal (each phrasing), with its words: what ClosestInstruction
// measures against, made once.
const std::vector<std::pair<std::string, std::vector<std::string>>>& RealizedInstructions() {
  static const auto realized = [] {
    std::vector<std::pair<std::string, std::vector<std::string>>> all;
    for (const Goal& goal : AllGoals()) {
      for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
        std::string text = Realize(goal, phrasing);
        std::vector<std::string> words = SplitSpaces(NormalizeText(text));
        all.emplace_back(std::move(text), std::move(words));
      }
    }
    return all;
  }();
  return realized;
}

}  // namespace

std::string RealizeRandom(const Goal& goal, PhrasingSplit split, std::mt19937_64& rng) {
  if (split == PhrasingSplit::kParseOnly) return RealizeParseOnlyRandom(goal, rng);
  const std::vector<Phrasing> phrasings = PhrasingsIn(goal.kind, split);
  std::uniform_int_distribution<size_t> pick(0, phrasings.size() - 1);
  return Realize(goal, phrasings[pick(rng)]);
}

std::vector<ParseOnlyForm> ParseOnlyForms(GoalKind kind) {
  using F = ParseOnlyForm;
  std::vector<ParseOnlyForm> forms = {F::kArticleA, F::kNoNouns, F::kOne,   F::kOtherVerb,
                                      F::kStatement, F::kWish,   F::kFiller};
  if (kind == GoalKind::kNear) forms.push_back(F::kOtherNear);
  if (kind == GoalKind::kRelation) forms.push_back(F::kOtherRelation);
  if (kind == GoalKind::kRegion) {
    forms.push_back(F::kTableTail);
    forms.push_back(F::kOtherPreposition);
    forms.push_back(F::kOtherRegionName);
  }
  return forms;
}

std::string RealizeParseOnly(const Goal& goal, const Phrasing& phrasing, ParseOnlyForm form) {
  // The verb-first order with the phrasing's verb, noun and wording, and the one form changed.
  // The phrasing's numbers also pick among a form's words, so that every word is measured.
  using F = ParseOnlyForm;
  const size_t pick = static_cast<size_t>(phrasing.verb * 3 + phrasing.noun + phrasing.paraphrase);
  auto noun_phrase = [&](Color color) {
    const std::string colour = ColorName(color);
    if (form == F::kNoNouns) return colour;
    if (form == F::kOne) return "the " + colour + " " + kOmittedNoun;
    return std::string(form == F::kArticleA ? "a " : "the ") + colour + " " + kNouns[phrasing.noun];
  };
  // A statement or a verbless command says where the block is, not where it goes to.
  const bool placed = form == F::kStatement || form == F::kWish;
  std::string target;
  switch (goal.kind) {
    case GoalKind::kRelation: {
      const int relation = static_cast<int>(goal.relation);
      const std::vector<std::string>& wordings =
          form == F::kOtherRelation ? kParseOnlyRelationPhrases[relation] : kRelationPhrases[relation];
      target = wordings[(form == F::kOtherRelation ? pick : phrasing.paraphrase) % wordings.size()] + " " +
               noun_phrase(goal.reference);
      break;
    }
    case GoalKind::kNear:
      target = (form == F::kOtherNear ? kParseOnlyNearPhrases[pick % kParseOnlyNearPhrases.size()]
                                      : kNearPhrases[phrasing.paraphrase]) +
               " " + noun_phrase(goal.reference);
      break;
    case GoalKind::kRegion: {
      const int region = static_cast<int>(goal.region);
      const bool side = IsSide(goal.region);
      const std::string preposition = form == F::kOtherPreposition || placed ? (side ? "on" : "at")
                                                                             : kRegionPrepositions[phrasing.paraphrase];
      std::string name = RegionName(goal.region);
      if (form == F::kOtherRegionName) {
        const std::vector<std::string>& names = kParseOnlyRegionNames[region];
        name = names.empty() ? kRegionAlternatives[region][pick % kRegionAlternatives[region].size()]
                             : names[pick % names.size()];
      }
      target = preposition + " the " + name;
      if (form == F::kTableTail) target += " " + kRegionTails[phrasing.noun % 2];
      break;
    }
  }
  if (form == F::kStatement) {
    // The modals training never says (template 2 says "should be", "must be", "needs to be", "is").
    static const std::vector<std::string> modals = {"has to be", "ought to be", "is to be", "goes"};
    return noun_phrase(goal.subject) + " " + modals[pick % modals.size()] + " " + target;
  }
  if (form == F::kWish) {
    static const std::vector<std::string> wishes = {"i want", "make sure"};
    const std::string& wish = wishes[pick % wishes.size()];
    return wish + " " + noun_phrase(goal.subject) + (wish == "make sure" ? " is " : " ") + target;
  }
  const std::string verb = form == F::kOtherVerb ? kParseOnlyVerbs[pick % kParseOnlyVerbs.size()] : kVerbs[phrasing.verb];
  if (form == F::kFiller) {
    // "all the way" leads to a region ("to", "into"); "so that it is" to a state.
    static const std::vector<std::string> fillers = {"over", "so that it is"}, region_fillers = {"over", "all the way", "so that it is"};
    const std::vector<std::string>& choices = goal.kind == GoalKind::kRegion ? region_fillers : fillers;
    std::string filler = choices[pick % choices.size()];
    if (goal.kind == GoalKind::kRegion && filler == "so that it is") {
      const bool side = IsSide(goal.region);
      target = std::string(side ? "on" : "in") + " the " + RegionName(goal.region);
    }
    return verb + " " + noun_phrase(goal.subject) + " " + filler + " " + target;
  }
  return verb + " " + noun_phrase(goal.subject) + " " + target;
}

std::string RealizeParseOnlyRandom(const Goal& goal, std::mt19937_64& rng) {
  // Each form is one change to a core phrasing (verb first, a core verb), as before the wider
  // training forms came, so that the split measures the same changes.
  std::vector<Phrasing> phrasings = PhrasingsIn(goal.kind, PhrasingSplit::kTrain);
  phrasings.erase(std::remove_if(phrasings.begin(), phrasings.end(),
                                 [](const Phrasing& p) { return p.template_id != 0 || p.verb >= kCoreVerbs; }),
                  phrasings.end());
  const std::vector<ParseOnlyForm> forms = ParseOnlyForms(goal.kind);
  std::uniform_int_distribution<size_t> pick_phrasing(0, phrasings.size() - 1), pick_form(0, forms.size() - 1);
  const Phrasing& phrasing = phrasings[pick_phrasing(rng)];
  return RealizeParseOnly(goal, phrasing, forms[pick_form(rng)]);
}

std::string ClosestInstruction(std::string_view text) {
  // Word-level edit distance to every realization of every goal; a word one letter away from
  // the instruction's word costs half a substitution, so misspellings pull toward their word.
  // Far longer than any instruction: nothing is near it (and the work stays bounded).
  constexpr size_t kMaxWords = 40;
  const std::vector<std::string> words = SplitSpaces(NormalizeText(text));
  if (words.empty() || words.size() > kMaxWords) return "";
  std::map<std::string, std::vector<double>> substitution;  // vocabulary word -> cost per input word
  for (const std::string& known : Vocabulary()) {
    std::vector<double>& costs = substitution[known];
    const size_t near = std::max<size_t>(1, known.size() / 4);
    for (const std::string& word : words) {
      const size_t apart = word.size() > known.size() ? word.size() - known.size() : known.size() - word.size();
      const int distance = apart > near ? static_cast<int>(apart) : EditDistance(word, known);
      costs.push_back(distance == 0 ? 0.0 : distance <= static_cast<int>(near) ? 0.5 : 1.0);
    }
  }
  std::string best;
  double best_cost = std::numeric_limits<double>::infinity();
  std::vector<double> previous(words.size() + 1), current(words.size() + 1);
  for (const auto& [candidate, known] : RealizedInstructions()) {
    for (size_t j = 0; j <= words.size(); ++j) previous[j] = static_cast<double>(j);
    for (size_t i = 1; i <= known.size(); ++i) {
      const std::vector<double>& costs = substitution.at(known[i - 1]);
      current[0] = static_cast<double>(i);
      for (size_t j = 1; j <= words.size(); ++j) {
        current[j] = std::min({previous[j] + 1, current[j - 1] + 1, previous[j - 1] + costs[j - 1]});
      }
      std::swap(previous, current);
    }
    if (previous[words.size()] < best_cost) {
      best_cost = previous[words.size()];
      best = candidate;
    }
  }
  return best;
}

std::string Describe(const Goal& goal) { return Realize(goal, Phrasing{}); }

std::string Statement(const Goal& goal) {
  const Phrasing plain;
  std::string target = TargetPhrase(goal, plain);
  if (goal.kind == GoalKind::kRegion) {
    const bool side = IsSide(goal.region);
    target = (side ? "on the " : "in the ") + std::string(RegionName(goal.region));
  }
  return NounPhrase(goal.subject, plain) + " is " + target;
}

ParseResult Parse(std::string_view text) {
  const std::vector<Word> words = SplitWords(text);
  // "on top (of)" stacks one block on another: refused, never read as the region "top".
  for (size_t w = 0; w + 1 < words.size(); ++w) {
    if (words[w].text == "on" && words[w + 1].text == "top") {
      return Failure(words, w + 1,
                     "a region after \"on\", not \"top\": \"on top\" stacks blocks, which this world has no goal "
                     "for (for the back of the table say \"to the top\")",
                     {});
    }
  }
  Matcher matcher(words);
  for (int kind = 0; kind < kNumGoalKinds; ++kind) {
    for (int t = 0; t < kNumParseTemplates; ++t) {
      if (!matcher.Match(kTemplates[kind][t])) continue;

      // A full match: read the goal off the slots, and the words the agent reads.
      const Color subject = static_cast<Color>(matcher.value(kSubject));
      const Color reference = static_cast<Color>(matcher.value(kReference));
      ParseResult result;
      result.ok = true;
      std::vector<std::string> reading;
      for (size_t w = 0; w < words.size(); ++w) {
        const bool polite = std::any_of(matcher.polite_words.begin(), matcher.polite_words.end(),
                                        [&](const auto& span) { return w >= span.first && w < span.first + span.second; });
        if (!polite) reading.push_back(words[w].text);
      }
      result.reading = Join(reading, " ");
      switch (static_cast<GoalKind>(kind)) {
        case GoalKind::kRelation:
          result.goal = Goal::MakeRelation(
              subject, static_cast<Relation>(matcher.value(kRelationPhrase)), reference);
          break;
        case GoalKind::kRegion:
          result.goal = Goal::MakeRegion(subject, static_cast<Region>(matcher.value(kRegionName)));
          result.notes = ReadingNotes(matcher.words(kRegionName));
          return result;
        case GoalKind::kNear:
          result.goal = Goal::MakeNear(subject, reference);
          if (*matcher.words(kNearPhrase) == std::vector<std::string>{"to"}) {
            result.notes.push_back("\"to the " + std::string(ColorName(reference)) + " block\" is read as near it");
          }
          break;
      }
      if (subject == reference) {
        return Failure(words, matcher.position(kReference),
                       "a colour other than the subject's (\"" + std::string(ColorName(subject)) +
                           "\"): a block cannot be placed relative to itself",
                       {});
      }
      return result;
    }
  }
  ParseResult failure = Failure(words, matcher.fail_position,
                                Join(matcher.expected_labels, " or ") +
                                    (matcher.expected_words.empty() ? "" : " (" + Join(matcher.expected_words, ", ") + ")"),
                                matcher.expected_words);
  if (matcher.fail_position < words.size()) {
    const bool could_end = std::find(matcher.expected_labels.begin(), matcher.expected_labels.end(),
                                     kEndOfInstruction) != matcher.expected_labels.end();
    failure.error.message += WhyNotAGoal(words[matcher.fail_position].text, could_end);
  }
  return failure;
}

std::vector<std::string> Vocabulary() {
  std::set<std::string> words;
  for (const Category& category : Categories()) {
    for (const Alternative& alternative : category.alternatives) {
      words.insert(alternative.words.begin(), alternative.words.end());
    }
  }
  return {words.begin(), words.end()};
}

std::vector<std::string> GrammarCorpus() {
  std::vector<std::string> corpus;
  for (const Goal& goal : AllGoals()) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
      if (phrasing.template_id == 0 && phrasing.verb < kCoreVerbs) corpus.push_back(NormalizeText(Realize(goal, phrasing)));
    }
  }
  return corpus;
}

}  // namespace higher
