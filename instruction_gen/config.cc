#include "instruction_gen/config.h"

#include "base/json_fields.h"

namespace higher {

const std::vector<ConfigField<GeneratorConfig>>& GeneratorConfigFields() {
  using C = GeneratorConfig;
  constexpr double kLargestRate = 1e3;  // learning rates: any positive one a person means
  static const std::vector<ConfigField<C>> fields = {
      IntKey("embedding_dim", &C::embedding_dim, 1, 1024),
      IntKey("hidden", &C::hidden, 1, 4096),
      NumberKey("learning_rate", &C::learning_rate, 0.0, kLargestRate, Ends::kLowOpen),
      IntKey("batch_size", &C::batch_size, 1, 65536),
      BoolKey("augment_colours", &C::augment_colours),
      BoolKey("pair_codes", &C::pair_codes),
      BoolKey("pair_geometry", &C::pair_geometry),
      TextKey("decoder", &C::decoder, {"goal", "text"}),
      BoolKey("input_feeding", &C::input_feeding),
      BoolKey("colour_keys", &C::colour_keys),
      BoolKey("describe_nothing", &C::describe_nothing),
      TextKey("start_from", &C::start_from),
      NumberKey("rehearsal_share", &C::rehearsal_share, 0.0, 1.0),
      IntKey("min_pairs", &C::min_pairs, 0, 10000000),
      IntKey("retrain_every", &C::retrain_every, 1, 10000000),
      NumberKey("target_accuracy", &C::target_accuracy, 0.0, 1.0, Ends::kLowOpen),
      IntKey("max_round_steps", &C::max_round_steps, 0, 1000000),
      IntKey("round_steps_per_work", &C::round_steps_per_work, 0, 1000000),
      NumberKey("validation_share", &C::validation_share, 0.0, 1.0, Ends::kHighOpen),
      IntKey("max_pairs", &C::max_pairs, 1, 10000000),
      TextKey("label_states", &C::label_states, {"final", "all"}),
      TextKey("describe_from", &C::describe_from, {"episode_start", "transition_start"}),
      BoolKey("label_successes", &C::label_successes),
      BoolKey("balance_label_kinds", &C::balance_label_kinds),
      BoolKey("redraw_goal_state", &C::redraw_goal_state),
      TextKey("candidates", &C::candidates, {"argmax", "sample", "beam"}),
      IntKey("num_candidates", &C::num_candidates, 1, kMaxNumCandidates),
      NumberKey("min_probability", &C::min_probability, 0.0, 1.0),
      BoolKey("require_parse", &C::require_parse),
      BoolKey("balance_kinds", &C::balance_kinds),
      BoolKey("checker_abstain", &C::checker_abstain),
      BoolKey("checker_reward", &C::checker_reward),
      BoolKey("consistent_reward", &C::consistent_reward),
      BoolKey("paraphrase", &C::paraphrase),
      NumberKey("checker_threshold", &C::checker_threshold, 0.0, 1.0, Ends::kOpen),
      IntKey("checker_steps", &C::checker_steps, 0, 1000000),
  };
  return fields;
}

GeneratorConfig GeneratorConfigFromJson(const nlohmann::json& json, const std::string& where) {
  const GeneratorConfig c = ConfigFromJson(GeneratorConfigFields(), json, where);
  Require(!(c.checker_reward && c.describe_from == "transition_start"), where + ".checker_reward",
          "the checker judges from the episode's start: it needs describe_from \"episode_start\"");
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

nlohmann::json GeneratorConfigToJson(const GeneratorConfig& c) { return FieldsToJson(GeneratorConfigFields(), c); }

}  // namespace higher
