// The instruction generator's configuration: the model, its training schedule during a run
// (as in the HIGhER paper's code), and the relabelling variants measured in docs/higher.md.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/config_fields.h"

namespace higher {

constexpr int kMaxNumCandidates = 16;  // num_candidates' upper limit: labels per described pair

struct GeneratorConfig {
  // Model: codes of each block and each ordered pair of blocks from (start state, described
  // state, their difference), then a decoder: "goal" scores every goal the scene allows (a
  // relation or "near" per pair, a region per block) and writes the best one in a training
  // phrasing; "text" is the HIGhER paper's GRU over SentencePiece tokens, attending over the
  // codes. The text decoder named the right blocks of a relation in the wrong direction in most
  // of its wrong relation descriptions (docs/higher.md).
  std::string decoder = "goal";
  int embedding_dim = 32;          // token embedding width
  int hidden = 128;                // encoder layers and GRU hidden width
  double learning_rate = 1e-3;     // Adam
  int batch_size = 64;             // pairs per training step
  // Permute the colours of each training pair (in its states and its words) at random: colours
  // are symmetric in this world, and the permutations multiply the data
  bool augment_colours = true;
  // Attend also over a code per ordered pair of blocks (their positions relative to each
  // other at the start and now, and their colours): relations and "near" are pairwise, and from
  // block codes alone the decoder named relations right 18% of the time (docs/higher.md).
  bool pair_codes = false;
  // The pair codes read, beside each offset, its length and its direction: a relation is a cone
  // around a direction within a distance, so each limit becomes one threshold of one input.
  bool pair_geometry = true;
  // Each decoder step also reads the codes the step before attended to (Luong's input
  // feeding), so one description keeps to the blocks it began with.
  bool input_feeding = true;
  // The attention's keys add a projection of the colours to the codes: a pair and its reverse
  // ("A left of B", "B right of A") then differ in a term the query can match linearly, where
  // before the decoder mixed them, naming A as the subject with B's direction (docs/higher.md).
  bool colour_keys = true;
  // The goal decoder also scores "nothing was achieved", trained on pairs whose instruction is
  // empty (a dataset's spans over which no goal came to hold): described from every transition's
  // start, many pairs achieve nothing, and a decoder that must name a goal names a wrong one.
  // Its description is the empty text, which relabelling never uses.
  bool describe_nothing = true;
  // With --relabel higher, start from this generator directory (`higher train-generator`): a
  // relative path is looked up from the working directory, then from the project's root (the
  // executable's parent's parent). The shipped one is the relation generator of
  // scripts/pretrain-relation-generator.sh. Empty: start from scratch and learn only from the
  // agent's own successes, as the HIGhER paper does. --generator DIR overrides it.
  std::string start_from = "models/relation_generator";
  // Share of each retraining batch drawn from the start_from generator's own training pairs
  // (its pairs.bin), the rest from the agent's successes: retrained on those alone, the
  // generator drifted to the region and near goals the agent achieves (docs/higher.md).
  double rehearsal_share = 0.5;
  // Online schedule: relabel only from min_pairs training pairs on (from scratch; a start_from
  // generator relabels from the first episode); retrain every retrain_every new successes, each
  // round until held-out token accuracy >= target_accuracy or max_round_steps training steps.
  int min_pairs = 300;
  int retrain_every = 150;
  double target_accuracy = 0.9;
  int max_round_steps = 400;
  // Training steps of a round per actor step (Work()), so that a round (up to 11 s here) runs
  // beside the learner's updates instead of stopping them; labels meanwhile come from the
  // generator as it trains. 0: a whole round at once when it is due.
  int round_steps_per_work = 1;
  double validation_share = 0.1;   // share of pairs held out to measure token accuracy
  int max_pairs = 20000;           // oldest pairs are dropped beyond this
  // Which states of a failed episode get descriptions: "final" (its last state) or "all"
  // (every state after the start, for `future` relabels).
  std::string label_states = "all";
  // What each description is of: "transition_start", (a transition's start, a later state), for
  // every transition of the episode, which is what oracle hindsight relabels with (a goal
  // achieved since that transition's start), and a relabel draws one of the labels of its own
  // (start, goal state); "episode_start", (the episode's start, a state), as the HIGhER paper
  // does, where a goal achieved early holds at the start of later transitions and teaches them
  // nothing (docs/higher.md).
  std::string describe_from = "transition_start";
  // Describe successful episodes too, not only failures (the paper's choice): their states before
  // the last achieved other goals, which oracle hindsight relabels them with.
  bool label_successes = true;
  // A relabel draws a goal kind first (uniformly among those its labels have, from the grammar's
  // parse), then a label of it, as oracle hindsight does (agent.balance_relabel_kinds).
  bool balance_label_kinds = false;
  // A relabel whose goal state the generator described as "nothing achieved" (or with only
  // goals that held already) takes another later state of the episode that it did describe,
  // instead of keeping the agent's own instruction (which oracle HER keeps). Off: it did not
  // lift held-out success (docs/higher.md has the figures).
  bool redraw_goal_state = false;
  // Candidates per described state: "argmax" (greedy), "sample" (num_candidates draws from the
  // decoder) or "beam" (the num_candidates best beams); a relabel draws one of its goal state's
  // candidates that does not hold where the transition starts. The default keeps every goal the
  // goal decoder gives at least min_probability of its 4 best: the reward then holds wherever a
  // state has the goal among its labels (one label per state: docs/higher.md). With the text
  // decoder a description's probability is spread over its phrasings: use argmax and 0 there.
  std::string candidates = "beam";
  int num_candidates = 4;
  double min_probability = 0.15;   // abstain when a description's (sequence) probability is lower
  // Abstain from descriptions the instruction grammar does not parse: they cannot be correct
  // instructions (the parser knows only the language, not the world). Off, a third of the first
  // generator's descriptions were such text (docs/higher.md).
  bool require_parse = true;
  // (d) draw training pairs with equal weight per goal kind of their instruction.
  bool balance_kinds = false;
  // (a) abstain unless a learned achievement checker accepts the description, and (b) reward
  // a relabelled transition where the checker says the description holds (instead of only at
  // the described state). The checker learns from the agent's own rewards, never the oracle.
  bool checker_abstain = false;
  bool checker_reward = false;
  // Without the checker's reward: a relabelled transition is rewarded wherever the generator
  // wrote the same description for that state (label_states "all"), and a transition whose
  // start already has it is not relabelled; off: reward only at the described state.
  bool consistent_reward = true;
  // A relabel says its label's goal in a training phrasing of the grammar drawn at random for
  // each sampled transition, as oracle hindsight does, instead of the one text the generator
  // wrote (one phrasing per start state and goal). With one text per transition, held-out
  // relation success at 20k env steps was 0.12 instead of 0.57 (docs/higher.md).
  // The reward still compares the generator's own texts. Text the grammar does not parse is
  // kept as written.
  bool paraphrase = true;
  double checker_threshold = 0.5;
  int checker_steps = 100;         // checker training steps per round
};

// The keys that fix the network's shape (widths and which parts it has), from one config to
// another: a generator directory's network needs its own shape, whatever the run's config says.
void CopyNetworkShape(const GeneratorConfig& from, GeneratorConfig* to);

// Every key of the generator section, with its range or choices (base/config_fields.h).
const std::vector<ConfigField<GeneratorConfig>>& GeneratorConfigFields();
GeneratorConfig GeneratorConfigFromJson(const nlohmann::json& json, const std::string& where = "generator");
nlohmann::json GeneratorConfigToJson(const GeneratorConfig& config);

}  // namespace higher
