// The instruction generator's configuration: the model, its training schedule during a run
// (as in the HIGhER paper's code), and the relabelling variants measured in docs/higher.md.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace higher {

struct GeneratorConfig {
  // Model: an MLP over (start state, described state, their difference) gives the first
  // hidden state of a GRU decoder over SentencePiece tokens.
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
  // Online schedule: relabel only from min_pairs successful episodes on; retrain every
  // retrain_every new pairs, each round until held-out token accuracy >= target_accuracy or
  // max_round_steps training steps.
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
  // Candidates per described state: "argmax" (greedy), "sample" (candidates draws from the
  // decoder) or "beam" (the candidates best beams); a relabel picks one uniformly.
  std::string candidates = "argmax";
  int num_candidates = 3;
  double min_probability = 0.0;    // abstain when a description's sequence probability is lower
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
  double checker_threshold = 0.5;
  int checker_steps = 100;         // checker training steps per round
};

GeneratorConfig GeneratorConfigFromJson(const nlohmann::json& json, const std::string& where = "generator");
nlohmann::json GeneratorConfigToJson(const GeneratorConfig& config);

}  // namespace higher
