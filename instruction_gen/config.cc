#include "instruction_gen/config.h"

#include "base/json_fields.h"

namespace higher {

GeneratorConfig GeneratorConfigFromJson(const nlohmann::json& json, const std::string& where) {
  GeneratorConfig c;
  JsonFields f(json, where);
  f.Read("embedding_dim", &c.embedding_dim);
  f.Read("hidden", &c.hidden);
  f.Read("learning_rate", &c.learning_rate);
  f.Read("batch_size", &c.batch_size);
  f.Read("augment_colours", &c.augment_colours);
  f.Read("pair_codes", &c.pair_codes);
  f.Read("pair_geometry", &c.pair_geometry);
  f.Read("decoder", &c.decoder);
  f.Read("input_feeding", &c.input_feeding);
  f.Read("colour_keys", &c.colour_keys);
  f.Read("describe_nothing", &c.describe_nothing);
  f.Read("start_from", &c.start_from);
  f.Read("rehearsal_share", &c.rehearsal_share);
  f.Read("min_pairs", &c.min_pairs);
  f.Read("retrain_every", &c.retrain_every);
  f.Read("target_accuracy", &c.target_accuracy);
  f.Read("max_round_steps", &c.max_round_steps);
  f.Read("round_steps_per_work", &c.round_steps_per_work);
  f.Read("validation_share", &c.validation_share);
  f.Read("max_pairs", &c.max_pairs);
  f.Read("label_states", &c.label_states);
  f.Read("describe_from", &c.describe_from);
  f.Read("label_successes", &c.label_successes);
  f.Read("balance_label_kinds", &c.balance_label_kinds);
  f.Read("redraw_goal_state", &c.redraw_goal_state);
  f.Read("candidates", &c.candidates);
  f.Read("num_candidates", &c.num_candidates);
  f.Read("min_probability", &c.min_probability);
  f.Read("require_parse", &c.require_parse);
  f.Read("balance_kinds", &c.balance_kinds);
  f.Read("checker_abstain", &c.checker_abstain);
  f.Read("checker_reward", &c.checker_reward);
  f.Read("consistent_reward", &c.consistent_reward);
  f.Read("paraphrase", &c.paraphrase);
  f.Read("checker_threshold", &c.checker_threshold);
  f.Read("checker_steps", &c.checker_steps);
  f.RejectUnknownKeys();

  // Ranges. Sizes and counts have upper bounds too, so that a typo cannot take the machine's memory
  // or stall a run (docs/config.md lists them).
  RequireWithin(c.embedding_dim, 1, 1024, f.Name("embedding_dim"));
  RequireWithin(c.hidden, 1, 4096, f.Name("hidden"));
  Require(c.learning_rate > 0, f.Name("learning_rate"), "must be positive");
  RequireWithin(c.batch_size, 1, 65536, f.Name("batch_size"));
  Require(c.decoder == "goal" || c.decoder == "text", f.Name("decoder"),
          "expected \"goal\" or \"text\", got \"" + c.decoder + "\"");
  Require(c.rehearsal_share >= 0 && c.rehearsal_share <= 1, f.Name("rehearsal_share"), "must be in [0, 1]");
  RequireWithin(c.min_pairs, 0, 10000000, f.Name("min_pairs"));
  RequireWithin(c.retrain_every, 1, 10000000, f.Name("retrain_every"));
  Require(c.target_accuracy > 0 && c.target_accuracy <= 1, f.Name("target_accuracy"), "must be in (0, 1]");
  RequireWithin(c.max_round_steps, 0, 1000000, f.Name("max_round_steps"));
  RequireWithin(c.round_steps_per_work, 0, 1000000, f.Name("round_steps_per_work"));
  Require(c.validation_share >= 0 && c.validation_share < 1, f.Name("validation_share"), "must be in [0, 1)");
  RequireWithin(c.max_pairs, 1, 10000000, f.Name("max_pairs"));
  Require(c.label_states == "final" || c.label_states == "all", f.Name("label_states"),
          "expected \"final\" or \"all\", got \"" + c.label_states + "\"");
  Require(c.describe_from == "episode_start" || c.describe_from == "transition_start", f.Name("describe_from"),
          "expected \"episode_start\" or \"transition_start\", got \"" + c.describe_from + "\"");
  Require(!(c.checker_reward && c.describe_from == "transition_start"), f.Name("checker_reward"),
          "the checker judges from the episode's start: it needs describe_from \"episode_start\"");
  Require(c.candidates == "argmax" || c.candidates == "sample" || c.candidates == "beam", f.Name("candidates"),
          "expected \"argmax\", \"sample\" or \"beam\", got \"" + c.candidates + "\"");
  Require(c.num_candidates >= 1 && c.num_candidates <= kMaxNumCandidates, f.Name("num_candidates"),
          "must be in 1.." + std::to_string(kMaxNumCandidates));
  Require(c.min_probability >= 0 && c.min_probability <= 1, f.Name("min_probability"), "must be in [0, 1]");
  Require(c.checker_threshold > 0 && c.checker_threshold < 1, f.Name("checker_threshold"), "must be in (0, 1)");
  RequireWithin(c.checker_steps, 0, 1000000, f.Name("checker_steps"));
  return c;
}

void CopyNetworkShape(const GeneratorConfig& from, GeneratorConfig* to) {
  to->decoder = from.decoder;
  to->embedding_dim = from.embedding_dim;
  to->hidden = from.hidden;
  to->pair_codes = from.pair_codes;
  to->pair_geometry = from.pair_geometry;
  to->input_feeding = from.input_feeding;
  to->colour_keys = from.colour_keys;
  to->describe_nothing = from.describe_nothing;
}

nlohmann::json GeneratorConfigToJson(const GeneratorConfig& c) {
  return {{"embedding_dim", c.embedding_dim},
          {"hidden", c.hidden},
          {"learning_rate", c.learning_rate},
          {"batch_size", c.batch_size},
          {"augment_colours", c.augment_colours},
          {"pair_codes", c.pair_codes},
          {"pair_geometry", c.pair_geometry},
          {"decoder", c.decoder},
          {"input_feeding", c.input_feeding},
          {"colour_keys", c.colour_keys},
          {"describe_nothing", c.describe_nothing},
          {"start_from", c.start_from},
          {"rehearsal_share", c.rehearsal_share},
          {"min_pairs", c.min_pairs},
          {"retrain_every", c.retrain_every},
          {"target_accuracy", c.target_accuracy},
          {"max_round_steps", c.max_round_steps},
          {"round_steps_per_work", c.round_steps_per_work},
          {"validation_share", c.validation_share},
          {"max_pairs", c.max_pairs},
          {"label_states", c.label_states},
          {"describe_from", c.describe_from},
          {"label_successes", c.label_successes},
          {"balance_label_kinds", c.balance_label_kinds},
          {"redraw_goal_state", c.redraw_goal_state},
          {"candidates", c.candidates},
          {"num_candidates", c.num_candidates},
          {"min_probability", c.min_probability},
          {"require_parse", c.require_parse},
          {"balance_kinds", c.balance_kinds},
          {"checker_abstain", c.checker_abstain},
          {"checker_reward", c.checker_reward},
          {"consistent_reward", c.consistent_reward},
          {"paraphrase", c.paraphrase},
          {"checker_threshold", c.checker_threshold},
          {"checker_steps", c.checker_steps}};
}

}  // namespace higher
