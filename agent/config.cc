#include "agent/config.h"

#include <limits>
#include <utility>

#include "base/json_fields.h"

namespace higher {

namespace {

// Rewards may be any number JSON holds.
constexpr std::pair<double, double> kAnyNumber = {std::numeric_limits<double>::lowest(), std::numeric_limits<double>::max()};

std::string TargetUpdateText(const AgentConfig& c) { return c.target_update == TargetUpdate::kHard ? "hard" : "polyak"; }
void SetTargetUpdate(AgentConfig* c, const std::string& text) {
  c->target_update = text == "hard" ? TargetUpdate::kHard : TargetUpdate::kPolyak;
}
std::string StrategyText(const AgentConfig& c) {
  return c.strategy == GoalStrategy::kFinal ? "final" : c.strategy == GoalStrategy::kEpisode ? "episode" : "future";
}
void SetStrategy(AgentConfig* c, const std::string& text) {
  c->strategy = text == "final" ? GoalStrategy::kFinal : text == "episode" ? GoalStrategy::kEpisode : GoalStrategy::kFuture;
}

}  // namespace

const std::vector<ConfigField<AgentConfig>>& AgentConfigFields() {
  using C = AgentConfig;
  static const std::vector<ConfigField<C>> fields = {
      IntKey("embedding_dim", &C::embedding_dim, 1, 1024),
      IntKey("gru_hidden", &C::gru_hidden, 1, 4096),
      TextKey("encoder", &C::encoder, {"flat", "bag", "gru"}),
      TextKey("state_net", &C::state_net, {"mlp", "blocks"}),
      BoolKey("slot_attention", &C::slot_attention),
      BoolKey("colour_free_code", &C::colour_free_code),
      IntKey("hidden", &C::hidden, 1, 4096),
      BoolKey("dueling", &C::dueling),
      BoolKey("film", &C::film),
      NumberKey("position_scale", &C::position_scale, 1e-3, 1e3),
      NumberKey("learning_rate", &C::learning_rate, 1e-8, 1.0),
      NumberKey("gamma", &C::gamma, 0.0, 0.999),
      IntKey("batch_size", &C::batch_size, 1, 65536),
      NumberKey("grad_clip", &C::grad_clip, 1e-6, 1e6),
      NumberKey("huber_delta", &C::huber_delta, 1e-6, 1e6),
      TextKey("loss", &C::loss, {"dqn", "cql", "bc"}),
      NumberKey("cql_weight", &C::cql_weight, 0.0, 1e3),
      EnumKey<C>("target_update", TargetUpdateText, SetTargetUpdate, {"polyak", "hard"}),
      NumberKey("tau", &C::tau, 1e-6, 1.0),
      IntKey("target_every", &C::target_every, 1, 1000000000),
      BoolKey("double_dqn", &C::double_dqn),
      BoolKey("clip_target", &C::clip_target),
      NumberKey("success_reward", &C::success_reward, kAnyNumber.first, kAnyNumber.second),
      NumberKey("step_reward", &C::step_reward, kAnyNumber.first, kAnyNumber.second),
      IntKey("n_step", &C::n_step, 1, 100),
      IntKey("max_nonfinite_in_a_row", &C::max_nonfinite_in_a_row, 1, 1000000000),
      NumberKey("epsilon_start", &C::epsilon_start, 0.0, 1.0),
      NumberKey("epsilon_end", &C::epsilon_end, 0.0, 1.0),
      IntKey("epsilon_steps", &C::epsilon_steps, 1, 1000000000),
      IntKey("replay_capacity", &C::replay_capacity, 100, 50000000),  // 168 bytes a state: 8.4 GB at most
      EnumKey<C>("strategy", StrategyText, SetStrategy, {"final", "future", "episode"}),
      IntKey("relabel_k", &C::relabel_k, 0, 64),
      BoolKey("balance_relabel_kinds", &C::balance_relabel_kinds),
      NumberKey("relabel_error", &C::relabel_error, 0.0, 1.0),
      TextKey("relabel_error_kind", &C::relabel_error_kind, {"false_goal", "wrong_attribute"}),
      IntKey("learning_starts", &C::learning_starts, 1, 1000000000),
      NumberKey("updates_per_step", &C::updates_per_step, 0.0, 64.0),
      IntKey("num_envs", &C::num_envs, 1, 1024),
      IntKey("env_threads", &C::env_threads, 0, 256),
      BoolKey("actor_thread", &C::actor_thread),
      IntKey("eval_every", &C::eval_every, 1, 1000000000),
      IntKey("eval_episodes", &C::eval_episodes, 1, 100000),
  };
  return fields;
}

AgentConfig AgentConfigFromJson(const nlohmann::json& json, const std::string& where) {
  return ConfigFromJson(AgentConfigFields(), json, where);
}

nlohmann::json AgentConfigToJson(const AgentConfig& c) { return FieldsToJson(AgentConfigFields(), c); }

}  // namespace higher
