#include "agent/config.h"

#include <cmath>

#include "base/json_fields.h"

namespace higher {

AgentConfig AgentConfigFromJson(const nlohmann::json& json, const std::string& where) {
  AgentConfig c;
  JsonFields f(json, where);
  f.Read("embedding_dim", &c.embedding_dim);
  f.Read("gru_hidden", &c.gru_hidden);
  f.Read("encoder", &c.encoder);
  Require(c.encoder == "flat" || c.encoder == "gru", f.Name("encoder"),
          "expected \"flat\" or \"gru\", got \"" + c.encoder + "\"");
  f.Read("state_net", &c.state_net);
  Require(c.state_net == "mlp" || c.state_net == "blocks", f.Name("state_net"),
          "expected \"mlp\" or \"blocks\", got \"" + c.state_net + "\"");
  f.Read("slot_attention", &c.slot_attention);
  f.Read("colour_free_code", &c.colour_free_code);
  f.Read("hidden", &c.hidden);
  f.Read("dueling", &c.dueling);
  f.Read("film", &c.film);
  f.Read("position_scale", &c.position_scale);
  f.Read("learning_rate", &c.learning_rate);
  f.Read("gamma", &c.gamma);
  f.Read("batch_size", &c.batch_size);
  f.Read("grad_clip", &c.grad_clip);
  f.Read("huber_delta", &c.huber_delta);
  std::string target = c.target_update == TargetUpdate::kHard ? "hard" : "polyak";
  f.Read("target_update", &target);
  Require(target == "hard" || target == "polyak", f.Name("target_update"),
          "expected \"polyak\" or \"hard\", got \"" + target + "\"");
  c.target_update = target == "hard" ? TargetUpdate::kHard : TargetUpdate::kPolyak;
  f.Read("tau", &c.tau);
  f.Read("target_every", &c.target_every);
  f.Read("double_dqn", &c.double_dqn);
  f.Read("clip_target", &c.clip_target);
  f.Read("success_reward", &c.success_reward);
  f.Read("step_reward", &c.step_reward);
  f.Read("n_step", &c.n_step);
  f.Read("max_nonfinite_in_a_row", &c.max_nonfinite_in_a_row);
  f.Read("epsilon_start", &c.epsilon_start);
  f.Read("epsilon_end", &c.epsilon_end);
  f.Read("epsilon_steps", &c.epsilon_steps);
  f.Read("replay_capacity", &c.replay_capacity);
  std::string strategy = c.strategy == GoalStrategy::kFinal     ? "final"
                         : c.strategy == GoalStrategy::kEpisode ? "episode"
                                                                : "future";
  f.Read("strategy", &strategy);
  Require(strategy == "final" || strategy == "future" || strategy == "episode", f.Name("strategy"),
          "expected \"final\", \"future\" or \"episode\", got \"" + strategy + "\"");
  c.strategy = strategy == "final"     ? GoalStrategy::kFinal
               : strategy == "episode" ? GoalStrategy::kEpisode
                                       : GoalStrategy::kFuture;
  f.Read("relabel_k", &c.relabel_k);
  f.Read("balance_relabel_kinds", &c.balance_relabel_kinds);
  f.Read("learning_starts", &c.learning_starts);
  f.Read("updates_per_step", &c.updates_per_step);
  f.Read("num_envs", &c.num_envs);
  f.Read("env_threads", &c.env_threads);
  f.Read("actor_thread", &c.actor_thread);
  f.Read("eval_every", &c.eval_every);
  f.Read("eval_episodes", &c.eval_episodes);
  f.RejectUnknownKeys();

  // Ranges. The upper bounds keep a typo from allocating the machine's memory or running
  // without end (docs/config.md lists them).
  auto within = [&](int value, int low, int high, const char* key) { RequireWithin(value, low, high, f.Name(key)); };
  within(c.embedding_dim, 1, 1024, "embedding_dim");
  within(c.gru_hidden, 1, 4096, "gru_hidden");
  within(c.hidden, 1, 4096, "hidden");
  within(c.batch_size, 1, 65536, "batch_size");
  within(c.target_every, 1, 1000000000, "target_every");
  within(c.n_step, 1, 100, "n_step");
  within(c.epsilon_steps, 1, 1000000000, "epsilon_steps");
  within(c.replay_capacity, 100, 50000000, "replay_capacity");  // 168 bytes a state: 8.4 GB at most
  within(c.relabel_k, 0, 64, "relabel_k");
  within(c.learning_starts, 1, 1000000000, "learning_starts");
  within(c.num_envs, 1, 1024, "num_envs");
  within(c.env_threads, 0, 256, "env_threads");
  within(c.eval_every, 1, 1000000000, "eval_every");
  within(c.eval_episodes, 1, 100000, "eval_episodes");
  auto in_range = [&](double value, double low, double high, const char* key) {
    Require(std::isfinite(value) && value >= low && value <= high, f.Name(key),
            "expected a number from " + std::to_string(low) + " to " + std::to_string(high));
  };
  in_range(c.position_scale, 1e-3, 1e3, "position_scale");
  in_range(c.learning_rate, 1e-8, 1.0, "learning_rate");
  in_range(c.max_nonfinite_in_a_row, 1, 1e9, "max_nonfinite_in_a_row");
  in_range(c.gamma, 0.0, 0.999, "gamma");
  in_range(c.grad_clip, 1e-6, 1e6, "grad_clip");
  in_range(c.huber_delta, 1e-6, 1e6, "huber_delta");
  in_range(c.tau, 1e-6, 1.0, "tau");
  in_range(c.epsilon_start, 0.0, 1.0, "epsilon_start");
  in_range(c.epsilon_end, 0.0, 1.0, "epsilon_end");
  in_range(c.updates_per_step, 0.0, 64.0, "updates_per_step");
  return c;
}

nlohmann::json AgentConfigToJson(const AgentConfig& c) {
  return {
      {"embedding_dim", c.embedding_dim},
      {"gru_hidden", c.gru_hidden},
      {"encoder", c.encoder},
      {"state_net", c.state_net},
      {"slot_attention", c.slot_attention},
      {"colour_free_code", c.colour_free_code},
      {"hidden", c.hidden},
      {"dueling", c.dueling},
      {"film", c.film}, {"position_scale", c.position_scale},
      {"learning_rate", c.learning_rate},
      {"gamma", c.gamma},
      {"batch_size", c.batch_size},
      {"grad_clip", c.grad_clip},
      {"huber_delta", c.huber_delta},
      {"target_update", c.target_update == TargetUpdate::kHard ? "hard" : "polyak"},
      {"tau", c.tau},
      {"target_every", c.target_every},
      {"double_dqn", c.double_dqn},
      {"clip_target", c.clip_target},
      {"success_reward", c.success_reward},
      {"step_reward", c.step_reward},
      {"n_step", c.n_step},
      {"max_nonfinite_in_a_row", c.max_nonfinite_in_a_row},
      {"epsilon_start", c.epsilon_start},
      {"epsilon_end", c.epsilon_end},
      {"epsilon_steps", c.epsilon_steps},
      {"replay_capacity", c.replay_capacity},
      {"strategy", c.strategy == GoalStrategy::kFinal     ? "final"
                   : c.strategy == GoalStrategy::kEpisode ? "episode"
                                                          : "future"},
      {"relabel_k", c.relabel_k},
      {"balance_relabel_kinds", c.balance_relabel_kinds},
      {"learning_starts", c.learning_starts},
      {"updates_per_step", c.updates_per_step},
      {"num_envs", c.num_envs},
      {"env_threads", c.env_threads},
      {"actor_thread", c.actor_thread},
      {"eval_every", c.eval_every},
      {"eval_episodes", c.eval_episodes},
  };
}

}  // namespace higher
