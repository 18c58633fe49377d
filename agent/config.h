// The agent's configuration: network, learner, exploration, replay with hindsight, collection.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/config_fields.h"

namespace higher {

enum class GoalStrategy { kFinal, kFuture, kEpisode };
enum class TargetUpdate { kPolyak, kHard };

struct AgentConfig {
  // Network: instruction encoder (embedding + GRU) and state MLP, FiLM-conditioned, dueling head
  int embedding_dim = 32;           // token embedding width
  int gru_hidden = 64;              // instruction encoding width
  // Instruction encoder: "bag" (the code from the sum of the token embeddings; with
  // slot_attention, each token's key from it and the two tokens before it: no word's position
  // is read, so the fronted word order reads as the trained one), "flat" (each position's
  // embedding, concatenated, through one layer) or "gru". docs/agent.md compares them.
  std::string encoder = "bag";
  // State network: "mlp" (the whole observation through two layers) or "blocks" (one shared
  // network per block slot, reading the block, the pusher and messages from the other blocks,
  // with each slot's pushes scored from its own code: the same weights whatever slot a colour
  // lands in). Needs the push world's observation layout (envs/goal.h). Blocks is the default:
  // held-out relation success 0.61 against 0.53 at 80k env steps, 0.30 against 0.10 at 20k
  // (docs/agent-history.md).
  std::string state_net = "blocks";
  // Blocks network: each slot's colour also queries the instruction's tokens (dot-product
  // attention over token embeddings with learned positions), so a slot reads whether and where
  // its colour is named rather than decoding that from one instruction code. At 20k env steps:
  // held-out relation success 0.66 against 0.30 without (docs/agent-history.md).
  bool slot_attention = true;
  // With slot attention: the instruction code (FiLM's input) reads colour words as <unk>, so it
  // carries what to do (relation, region, near) and the slots' attention alone says which
  // blocks. Held-out goals are unseen colour-relation combinations; this makes them look like
  // training ones to the code: held-out relation success 0.99 against 0.72 at 100k env steps.
  bool colour_free_code = true;
  int hidden = 64;                  // width of the state layers (blocks 64 ran as well as 128, 1.8x faster)
  bool dueling = true;              // Q = V + A − mean(A)
  bool film = true;                 // FiLM-condition the state layers (else only the concatenated code)
  // Factor on block and pusher positions (metres within +-0.4) before the first layer: 4 gave
  // held-out success 0.81 against 0.63-0.67 at 80k env steps (docs/agent-history.md)
  double position_scale = 4.0;
  // Learner: double DQN, Huber loss, Adam
  double learning_rate = 5e-4;
  double gamma = 0.5;               // discount (0.5 learnt faster than 0.8 in the first prototype)
  int batch_size = 128;
  double grad_clip = 10.0;          // global gradient-norm clip
  double huber_delta = 1.0;
  // What the update minimises (docs/agent.md, "Learning from datasets"): "dqn" (the TD loss),
  // "cql" (the TD loss plus cql_weight x the log-sum-exp of Q over actions minus the data
  // action's Q: conservative Q-learning for discrete actions, against the values offline DQN
  // extrapolates to actions the data never took) or "bc" (behaviour cloning: that cross-entropy
  // alone, on the rows whose goal is reached later in their episode, own or relabelled).
  std::string loss = "dqn";
  double cql_weight = 1.0;
  TargetUpdate target_update = TargetUpdate::kPolyak;
  double tau = 0.005;               // Polyak rate per update
  int target_every = 500;           // hard copy period, in updates
  bool double_dqn = true;
  bool clip_target = true;          // clip bootstrapped targets to the returns rewards allow: keeps Q bounded
  double success_reward = 1.0;      // reward on reaching the goal (relabelled transitions) ...
  double step_reward = 0.0;         // ... and on every other step
  int n_step = 1;                   // n-step returns (1: one-step TD)
  // Training stops with an error after this many updates in a row whose loss or Q was not
  // finite (each such update is skipped and counted in the metrics).
  int max_nonfinite_in_a_row = 100;
  // Exploration: epsilon decays linearly per env step
  double epsilon_start = 1.0;
  double epsilon_end = 0.05;
  int epsilon_steps = 50000;
  // Replay with hindsight, relabelled at sample time
  int replay_capacity = 300000;     // stored states (an episode of T steps uses T + 1)
  GoalStrategy strategy = GoalStrategy::kFuture;
  int relabel_k = 4;                // relabels per real transition: a share k/(k+1) of each batch
  bool balance_relabel_kinds = true; // oracle relabels draw a goal kind first, then a goal of it
  // Labeller error on purpose (agent/mislabelling.h): this share of relabels, oracle or
  // generator, says a wrong goal of relabel_error_kind ("false_goal": any goal false in the goal
  // state; "wrong_attribute": the true goal with one colour, relation or region changed).
  double relabel_error = 0;
  std::string relabel_error_kind = "false_goal";
  int learning_starts = 2000;       // transitions stored before the first update
  double updates_per_step = 0.5;    // gradient updates per environment step
  // Collection and evaluation
  int num_envs = 8;                 // environments stepped together
  int env_threads = 0;              // their worker threads (0: stepped by the thread that collects)
  // Collection (acting, env stepping, a generator's labelling) on a thread of its own beside
  // the learner's updates, with the same results as one thread: both meet after every vector
  // step, where episodes enter the buffer and the actor's copy of the network is refreshed.
  bool actor_thread = true;
  int eval_every = 20000;           // env steps between evaluations (and checkpoints)
  int eval_episodes = 300;          // per evaluation split
};

// Every key of the agent section, with its range or choices (base/config_fields.h).
const std::vector<ConfigField<AgentConfig>>& AgentConfigFields();
AgentConfig AgentConfigFromJson(const nlohmann::json& json, const std::string& where = "agent");
nlohmann::json AgentConfigToJson(const AgentConfig& config);

}  // namespace higher
