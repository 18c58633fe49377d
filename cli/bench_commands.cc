// higher bench: random, env, all (figures printed as JSON, measured in one run), learn and
// compare (training runs over relabel sources, variants and seeds).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>
#include <vector>

#include "agent/learner.h"
#include "agent/relabel.h"
#include "agent/replay.h"
#include "agent/throughput.h"
#include "agent/train.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "cli/train_options.h"
#include "base/file_util.h"
#include "base/stats.h"
#include "envs/block_world.h"
#include "envs/vec_env.h"
#include "instruction_gen/higher_relabel.h"
#include "instruction_gen/models.h"

namespace higher {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : (values[n / 2 - 1] + values[n / 2]) / 2;
}

// Successes of a uniformly random push policy over episodes [begin, end) of one goal kind.
int RandomSuccesses(std::shared_ptr<const WorldModel> model, GoalKind kind, uint64_t seed,
                    int begin, int end) {
  BlockWorld world(model);
  world.mutable_sampler().SetOnlyKind(kind);
  std::vector<float> observation(world.observation_size());
  std::mt19937_64 rng(seed * 1000003 + static_cast<uint64_t>(kind) * 7919 + begin);
  std::uniform_int_distribution<int> action(0, world.num_actions() - 1);
  int successes = 0;
  for (int episode = begin; episode < end; ++episode) {
    world.Reset(seed * 1000003 + static_cast<uint64_t>(kind) * 100000 + episode, observation.data());
    StepResult result;
    do {
      world.Step(action(rng), observation.data(), &result);
    } while (!result.terminated && !result.truncated);
    successes += result.terminated ? 1 : 0;
  }
  return successes;
}

}  // namespace

int RunBenchRandom(const BenchOptions& options) {
  const EnvConfig config = LoadProjectConfig(options.config, options.blocks).env;
  auto model = std::make_shared<const WorldModel>(config);
  const auto start = Clock::now();

  // Each kind's episodes split over two threads (the machine has two cores).
  nlohmann::json by_kind;
  double weighted = 0, total_weight = 0;
  for (int k = 0; k < kNumGoalKinds; ++k) {
    const GoalKind kind = static_cast<GoalKind>(k);
    const int half = options.episodes / 2;
    int second = 0;
    std::thread helper([&] { second = RandomSuccesses(model, kind, options.seed, half, options.episodes); });
    const int first = RandomSuccesses(model, kind, options.seed, 0, half);
    helper.join();
    const double rate = static_cast<double>(first + second) / options.episodes;
    by_kind[GoalKindName(kind)] = rate;
    weighted += config.task_weights[k] * rate;
    total_weight += config.task_weights[k];
  }

  const nlohmann::json out = {
      {"success_rate", weighted / total_weight},
      {"by_kind", by_kind},
      {"episodes_per_kind", options.episodes},
      {"blocks", config.num_blocks},
      {"max_steps", config.max_steps},
      {"relation_cos", config.relation_cos},
      {"relation_distance", config.relation_distance},
      {"near_distance", config.near_distance},
      {"seed", options.seed},
      {"wall_s", Seconds(start)},
  };
  std::cout << (options.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

nlohmann::json MeasureEnv(const EnvConfig& config, double seconds, int rounds, uint64_t seed) {
  auto model = std::make_shared<const WorldModel>(config);
  const mjModel* m = model->model();
  BlockWorld world(model);
  std::vector<float> observation(world.observation_size());
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> action(0, world.num_actions() - 1);
  uint64_t episode = seed;
  world.Reset(episode++, observation.data());

  // The raw limit replays the same episodes as a bare mj_step loop: restore the episode's
  // start, place the pusher, step the servo pattern; no observations, oracle or task sampling.
  mjData* raw = mj_makeData(m);
  const double range = config.table_size / 2 + config.push_gap;

  // Alternate rounds of the two loops so that machine noise hits both alike.
  std::vector<double> agent_rates, physics_rates, raw_rates;
  for (int round = 0; round < rounds; ++round) {
    // The environment: random pushes, resets included; record each episode's start and actions.
    std::vector<std::vector<mjtNum>> starts = {{world.data()->qpos, world.data()->qpos + m->nq}};
    std::vector<std::vector<int>> actions(1);
    long pushes = 0, physics_steps = 0;
    auto start = Clock::now();
    while (Seconds(start) < seconds) {
      for (int i = 0; i < 100; ++i) {
        StepResult result;
        const int a = action(rng);
        world.Step(a, observation.data(), &result);
        actions.back().push_back(a);
        ++pushes;
        physics_steps += result.physics_steps;
        if (result.terminated || result.truncated) {
          world.Reset(episode++, observation.data());
          starts.emplace_back(world.data()->qpos, world.data()->qpos + m->nq);
          actions.emplace_back();
        }
      }
    }
    const double env_seconds = Seconds(start);
    agent_rates.push_back(pushes / env_seconds);
    physics_rates.push_back(physics_steps / env_seconds);

    // The bare loop over the same episodes and pushes.
    long raw_steps = 0;
    start = Clock::now();
    for (size_t e = 0; e < starts.size(); ++e) {
      mj_resetData(m, raw);
      std::copy(starts[e].begin(), starts[e].end(), raw->qpos);
      for (const int a : actions[e]) {
        const Eigen::Vector2d direction = PushDirection(a % kNumDirections);
        const mjtNum* block = raw->qpos + model->block_qpos(a / kNumDirections);
        for (int axis = 0; axis < 2; ++axis) {
          raw->qpos[model->pusher_qpos(axis)] =
              std::clamp(block[axis] - config.push_gap * direction[axis], -range, range);
          raw->qvel[model->pusher_qvel(axis)] = 0;
        }
        for (int i = 0; i < config.push_steps + config.settle_steps; ++i, ++raw_steps) {
          const double speed = i < config.push_steps ? config.push_speed : -config.push_speed;
          raw->ctrl[model->pusher_actuator(0)] = speed * direction.x();
          raw->ctrl[model->pusher_actuator(1)] = speed * direction.y();
          mj_step(m, raw);
        }
      }
    }
    raw_rates.push_back(raw_steps / Seconds(start));
  }
  mj_deleteData(raw);

  const double physics = Median(physics_rates), bare = Median(raw_rates);
  return {
      {"agent_steps_per_s", Median(agent_rates)},
      {"physics_steps_per_s", physics},
      {"raw_physics_steps_per_s", bare},
      {"overhead_ratio", physics / bare},
      {"rounds", rounds},
      {"seconds_per_round", seconds},
      {"threads", 1},
  };
}

int RunBenchEnv(const BenchOptions& options) {
  const EnvConfig config = LoadProjectConfig(options.config).env;
  if (config.action_mode != ActionMode::kDiscretePush) {
    std::cerr << "higher: bench env measures the push mode; set env.action_mode to \"push\"\n";
    return 2;
  }
  const nlohmann::json out = MeasureEnv(config, options.seconds, options.rounds, options.seed);
  std::cout << (options.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

namespace {

constexpr int kGeneratorStepsBeforeLabelling = 240;  // bench all: as many as 5 timed rounds give

// Env steps per second of a VecEnv of `num_envs` worlds on `threads` workers (0: the caller),
// random pushes, each world reset where its episode ends.
double VecEnvRate(const std::shared_ptr<const WorldModel>& model, int num_envs, int threads, double seconds,
                  uint64_t seed) {
  VecEnv envs(model, num_envs, GoalSplit::kTrain, threads);
  const int obs = envs.observation_size();
  std::vector<float> observations(static_cast<size_t>(num_envs) * obs);
  std::vector<int> actions(num_envs);
  std::vector<StepResult> results(num_envs);
  std::vector<uint64_t> seeds(num_envs);
  for (int i = 0; i < num_envs; ++i) seeds[i] = seed + i;
  envs.Reset(seeds.data(), observations.data());
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> action(0, envs.num_actions() - 1);
  uint64_t next_seed = seed + num_envs;
  long steps = 0;
  const auto start = Clock::now();
  while (Seconds(start) < seconds) {
    for (int& a : actions) a = action(rng);
    envs.Step(actions.data(), observations.data(), results.data());
    steps += num_envs;
    for (int i = 0; i < num_envs; ++i) {
      if (results[i].terminated || results[i].truncated) envs.env(i).Reset(next_seed++, observations.data() + i * obs);
    }
  }
  return steps / Seconds(start);
}

// Random-policy episodes into the buffer, with their sampled instructions as tokens.
void FillWithRandomEpisodes(const std::shared_ptr<const WorldModel>& model, const Tokenizer& tokenizer,
                            int episodes, uint64_t seed, ReplayBuffer* replay) {
  BlockWorld world(model);
  const int obs = world.observation_size();
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> action(0, world.num_actions() - 1);
  std::vector<int32_t> tokens(tokenizer.max_length());
  for (int e = 0; e < episodes; ++e) {
    std::vector<float> states(obs);
    world.Reset(seed * 7919 + e, states.data());
    const int count = tokenizer.EncodePadded(RealizeRandom(world.goal(), PhrasingSplit::kTrain, rng), tokens.data());
    std::vector<int> actions;
    std::vector<float> rewards;
    StepResult result;
    do {
      actions.push_back(action(rng));
      states.resize(states.size() + obs);
      world.Step(actions.back(), states.data() + states.size() - obs, &result);
      rewards.push_back(result.reward);
    } while (!result.terminated && !result.truncated);
    replay->Add(states.data(), static_cast<int>(actions.size()), actions.data(), rewards.data(), result.terminated,
                tokens.data(), count);
  }
}

// Median seconds per call of `work` over rounds of `calls` calls.
double TimePerCall(int rounds, int calls, const std::function<void()>& work) {
  std::vector<double> per_call;
  for (int round = 0; round <= rounds; ++round) {
    const auto start = Clock::now();
    for (int i = 0; i < calls; ++i) work();
    if (round > 0) per_call.push_back(Seconds(start) / calls);  // round 0 warms up
  }
  return Median(per_call);
}

// A VecEnv of the training's size, stepped on the caller's thread and on 1 and 2 workers.
nlohmann::json MeasureVecEnv(const std::shared_ptr<const WorldModel>& model, int num_envs, const BenchAllOptions& options) {
  std::vector<std::vector<double>> rates(3);
  for (int round = 0; round < options.rounds; ++round) {
    for (int threads = 0; threads < 3; ++threads) {
      rates[threads].push_back(VecEnvRate(model, num_envs, threads, options.seconds, options.seed + round));
    }
  }
  return {{"num_envs", num_envs},
          {"env_steps_per_s_caller", Median(rates[0])},
          {"env_steps_per_s_1_thread", Median(rates[1])},
          {"env_steps_per_s_2_threads", Median(rates[2])},
          {"ratio_2_threads_to_1", Median(rates[2]) / Median(rates[1])}};
}

// The generator's training steps and decoding, then HIGhER's labelling of the buffer with it;
// returns the source (active at once) for the replay measurements.
std::unique_ptr<HigherRelabel> MeasureGenerator(const ProjectConfig& project, const Tokenizer& tokenizer,
                                                const ReplayBuffer& replay, const BenchAllOptions& options,
                                                nlohmann::json* out) {
  const int obs_size = replay.observation_size(), token_length = replay.token_length();
  // Generator: training steps on (start, end, instruction) pairs of those episodes (what the
  // text says is not checked: only time is measured here), then batched greedy decoding.
  GeneratorConfig generator_config = project.generator;
  InstructionGenerator generator(generator_config, obs_size, tokenizer.vocab_size(), token_length, options.seed);
  generator.SetTokenizer(tokenizer);
  PairSet pairs(obs_size, token_length);
  for (int64_t id = 0; id < replay.episodes_stored(); ++id) {
    const EpisodeView e = replay.Episode(id);
    pairs.Add(e.state(0), e.state(e.length), e.tokens, e.token_count, -1);
  }
  std::vector<int> rows(generator_config.batch_size);
  std::mt19937_64 pair_rng(options.seed);
  auto train_step = [&] {
    for (int& row : rows) row = static_cast<int>(pair_rng() % pairs.size());
    generator.TrainStep(pairs, rows);
  };
  const double train_step_s = TimePerCall(options.rounds, 40, train_step);
  // Enough steps, timed or not, that the generator writes text the grammar parses (else the
  // source would keep no labels to time).
  while (generator.steps() < kGeneratorStepsBeforeLabelling) train_step();
  nlohmann::json decode;
  for (const int n : {10, 64}) {
    const double s = TimePerCall(options.rounds, 10, [&] { generator.Greedy(pairs.starts.data(), pairs.ends.data(), n); });
    decode["instructions_per_s_batch_" + std::to_string(n)] = n / s;
  }

  // HIGhER's source with that generator, active at once: it describes every stored failure.
  generator_config.min_pairs = 0;
  auto higher_source = std::make_unique<HigherRelabel>(generator_config, tokenizer, replay, options.seed);
  HigherRelabel& higher = *higher_source;
  higher.LoadGenerator(generator.Serialize());
  const auto label_start = Clock::now();
  for (int64_t id = 0; id < replay.episodes_stored(); ++id) higher.OnEpisodeStored(replay.Episode(id));
  const double label_seconds = Seconds(label_start);
  higher.Publish();
  std::vector<IssuedLabel> labels;
  higher.TakeIssued(&labels);
  (*out)["generator"] = {{"decode", decode},
                         {"train_step_s", train_step_s},
                         {"round_s_at_max_steps", train_step_s * generator_config.max_round_steps},
                         {"max_round_steps", generator_config.max_round_steps},
                         {"labelling_s_per_episode", label_seconds / replay.episodes_stored()},
                         {"episodes_stored", replay.episodes_stored()},
                         {"labels_kept", labels.size()}};
  return higher_source;
}

// Sampling and relabelling a batch (none, the generator's labels, the oracle's) against one
// learner update, and the learner against bare libtorch.
void MeasureReplayAndLearner(const ProjectConfig& project, const Tokenizer& tokenizer, const ReplayBuffer& replay,
                             HigherRelabel* higher, const BenchAllOptions& options, nlohmann::json* out) {
  const AgentConfig& agent = project.agent;
  const int obs_size = replay.observation_size(), token_length = replay.token_length();
  // Replay: sampling and relabelling a batch, against one learner update.
  const SampleOptions sample = SampleOptionsFor(agent);
  const InstructionTable table(tokenizer, PhrasingSplit::kTrain);
  OracleRelabel oracle(project.env, table, agent.balance_relabel_kinds);
  std::mt19937_64 rng(options.seed);
  Batch batch;
  auto sample_time = [&](RelabelSource* source, double* relabelled_share) {
    int64_t relabelled = 0, rows = 0;
    const double s = TimePerCall(options.rounds, 200, [&] {
      replay.Sample(sample, source, rng, &batch);
      relabelled += batch.relabelled;
      rows += batch.size;
    });
    if (relabelled_share != nullptr) *relabelled_share = static_cast<double>(relabelled) / rows;
    return s;
  };
  double generator_share = 0, oracle_share = 0;
  const double sample_none = sample_time(nullptr, nullptr), sample_generator = sample_time(higher, &generator_share);
  const double sample_oracle = sample_time(&oracle, &oracle_share);  // last: its batch is the learner's below
  const LearnerTiming learner = TimeLearner(agent, obs_size, project.env.num_blocks * kNumDirections,
                                            tokenizer.vocab_size(), token_length, ColourTokenIds(tokenizer), batch,
                                            options.rounds, 50);
  (*out)["replay"] = {{"batch_size", agent.batch_size},
                      {"sample_s_no_relabel", sample_none},
                      {"sample_s_oracle", sample_oracle},
                      {"sample_s_generator", sample_generator},
                      {"relabelled_share_oracle", oracle_share},
                      {"relabelled_share_generator", generator_share},
                      {"share_of_update_oracle", sample_oracle / learner.update_s},
                      {"share_of_update_generator", sample_generator / learner.update_s},
                      {"bytes_per_state", static_cast<double>(replay.bytes()) / replay.capacity()},
                      {"capacity_states", replay.capacity()}};
  (*out)["learner"] = {{"update_s", learner.update_s},
                       {"updates_per_s", 1 / learner.update_s},
                       {"raw_step_s", learner.raw_step_s},
                       {"raw_dqn_s", learner.raw_dqn_s},
                       {"ratio_to_raw_step", learner.raw_step_s / learner.update_s},
                       {"ratio_to_raw_dqn", learner.raw_dqn_s / learner.update_s},
                       {"matmul_flops_per_update", learner.update_flops},
                       {"peak_gflops", learner.peak_flops_per_s / 1e9},
                       {"achieved_gflops", learner.update_flops / learner.update_s / 1e9},
                       {"share_of_peak", learner.update_flops / learner.update_s / learner.peak_flops_per_s},
                       {"act_s", learner.act_s},
                       {"act_rows", learner.act_rows},
                       {"act_s_per_env_step", learner.act_s / learner.act_rows}};
}

// End to end: `higher train --relabel oracle` on one thread and with the actor thread, in
// alternating runs (a 2-episode evaluation at the end only).
nlohmann::json MeasureEndToEnd(const ProjectConfig& project, const BenchAllOptions& options) {
  const AgentConfig& agent = project.agent;
  std::vector<double> walls[2], updates_per_s[2], env_steps_per_s[2];
  const std::string scratch = (std::filesystem::temp_directory_path() /
                               ("higher-bench-all-" + std::to_string(::getpid()))).string();
  for (int round = 0; round < options.train_rounds; ++round) {
    for (int mode = 0; mode < 2; ++mode) {
      std::cerr << "bench all: training " << options.train_steps << " env steps, "
                << (mode == 0 ? "one thread" : "actor thread") << " (run " << round + 1 << ")\n";
      TrainOptions train;
      train.env = project.env;
      train.agent = agent;
      train.agent.actor_thread = mode == 1;
      train.agent.eval_every = static_cast<int>(options.train_steps);
      train.agent.eval_episodes = 2;
      train.tokenizer = project.tokenizer;
      train.relabel = RelabelKind::kOracle;
      train.steps = options.train_steps;
      train.seed = options.seed;
      train.out = scratch + "/run";
      std::filesystem::remove_all(scratch);
      const auto start = Clock::now();
      const nlohmann::json line = Train(train);
      const double wall = Seconds(start);
      walls[mode].push_back(wall);
      env_steps_per_s[mode].push_back(line.at("env_steps").get<double>() / wall);
      updates_per_s[mode].push_back(line.at("updates").get<double>() / wall);
    }
  }
  std::filesystem::remove_all(scratch);
  auto mode_json = [&](int mode) {
    return nlohmann::json{{"wall_s", Median(walls[mode])},
                          {"env_steps_per_s", Median(env_steps_per_s[mode])},
                          {"updates_per_s", Median(updates_per_s[mode])}};
  };
  return {{"env_steps", options.train_steps},
          {"runs_per_mode", options.train_rounds},
          {"serial", mode_json(0)},
          {"actor_thread", mode_json(1)},
          {"speedup", Median(walls[0]) / Median(walls[1])}};
}

}  // namespace

int RunBenchAll(const BenchAllOptions& options) {
  const ProjectConfig project = LoadProjectConfig(options.config, options.overrides);
  if (project.env.action_mode != ActionMode::kDiscretePush) {
    std::cerr << "higher: bench all measures the push mode; set env.action_mode to \"push\"\n";
    return 2;
  }
  UseOneComputeThread();
  auto model = std::make_shared<const WorldModel>(project.env);
  const Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), project.tokenizer);
  nlohmann::json out = {{"machine", {{"cores", std::thread::hardware_concurrency()}}}};
  std::cerr << "bench all: env\n";

  // Environment: one world against a bare mj_step loop; a VecEnv of the training's size on 0-2 workers.
  out["env"] = MeasureEnv(project.env, options.seconds, options.rounds, options.seed);
  out["vec_env"] = MeasureVecEnv(model, project.agent.num_envs, options);

  // A buffer of random-policy episodes; the generator learns from it and labels it.
  std::cerr << "bench all: replay and generator\n";
  ReplayBuffer replay(project.agent.replay_capacity, ObservationSize(project.env.num_blocks), tokenizer.max_length());
  FillWithRandomEpisodes(model, tokenizer, 600, options.seed, &replay);
  const std::unique_ptr<HigherRelabel> higher = MeasureGenerator(project, tokenizer, replay, options, &out);
  std::cerr << "bench all: replay and learner\n";
  MeasureReplayAndLearner(project, tokenizer, replay, higher.get(), options, &out);
  out["end_to_end"] = MeasureEndToEnd(project, options);
  out["rounds"] = options.rounds;
  std::cout << (options.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

int RunBenchLearn(const BenchLearnOptions& command) {
  const ProjectConfig config = LoadProjectConfig(command.config);
  nlohmann::json out = {{"env_steps", command.steps}, {"seed", command.seed}};
  for (const char* relabel : {"oracle", "none"}) {
    TrainOptions options = OptionsFromConfig(config, ParseRelabel(relabel));
    options.steps = command.steps;
    options.seed = command.seed;
    options.out = command.out + "/" + relabel;
    std::filesystem::remove_all(options.out);  // a benchmark starts afresh
    const nlohmann::json last = TrainWithProgress(options, relabel);
    out[relabel] = {{"success_heldout_relation", last["success_heldout_by_kind"].value("relation", 0.0)},
                    {"success_heldout", last["success_heldout"]},
                    {"success_heldout_phrasings", last["success_heldout_phrasings"]},
                    {"success_train", last["success_train"]},
                    {"success_train_by_kind", last["success_train_by_kind"]},
                    {"wall_s", last["wall_s"]},
                    {"updates", last["updates"]},
                    {"mean_q", last["mean_q"]},
                    {"run", options.out}};
  }
  std::cout << (command.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

namespace {

// The variants bench compare knows: a relabel source and config overrides on top of --config.
// The `higher` ones start from generator.start_from (the shipped relation generator, or
// --generator DIR) unless they say otherwise.
struct Variant {
  RelabelKind relabel;
  std::vector<std::string> overrides;
};

// The ladder from the HIGhER paper's recipe to the default (docs/higher.md, "The ladder"): rung 0
// is the recipe, each later rung adds the default's next addition in the order they were made,
// and the last is the default. Rung r holds the overrides of rungs 0..r.
struct Rung {
  const char* name;
  std::vector<std::string> adds;
};
const std::vector<Rung>& LadderRungs() {
  static const std::vector<Rung> rungs = {
      // The recipe: a GRU that writes text, from scratch, trained on the agent's successes,
      // relabelling a failure's final state (described from its start) with its own argmax text.
      {"higher-paper",
       {"generator.decoder=\"text\"", "generator.start_from=\"\"", "generator.label_states=\"final\"",
        "generator.describe_from=\"episode_start\"", "generator.label_successes=false", "generator.candidates=\"argmax\"",
        "generator.min_probability=0", "generator.require_parse=false", "generator.consistent_reward=false",
        "generator.paraphrase=false", "generator.augment_colours=false", "generator.input_feeding=false",
        "generator.colour_keys=false", "generator.pair_geometry=false", "generator.describe_nothing=false"}},
      // Every state of a failure described, for `future` relabels (the first build's).
      {"ladder-1-all-states", {"generator.label_states=\"all\""}},
      // Training pairs with their colours permuted.
      {"ladder-2-colour-augment", {"generator.augment_colours=true"}},
      // Text the grammar does not parse is never a relabel.
      {"ladder-3-parse", {"generator.require_parse=true"}},
      // Rewarded wherever the generator wrote the same text.
      {"ladder-4-consistent-reward", {"generator.consistent_reward=true"}},
      // Started from a text decoder pretrained on the relation generator's dataset, retrained
      // with rehearsal of its pairs.
      {"ladder-5-pretrained", {"generator.start_from=\"models/relation_generator_text\""}},
      // The goal decoder (the shipped relation generator) and its candidates: every goal with
      // at least min_probability of its 4 best.
      {"ladder-6-goal-decoder",
       {"generator.decoder=\"goal\"", "generator.start_from=\"models/relation_generator\"", "generator.candidates=\"beam\"",
        "generator.min_probability=0.15", "generator.input_feeding=true", "generator.colour_keys=true",
        "generator.pair_geometry=true", "generator.describe_nothing=true"}},
      // Described from every transition's start, successes too.
      {"ladder-7-transition-start", {"generator.describe_from=\"transition_start\"", "generator.label_successes=true"}},
      // Each relabel in a training phrasing drawn for it: the default.
      {"ladder-8-paraphrase", {"generator.paraphrase=true"}},
  };
  return rungs;
}

const std::map<std::string, Variant>& Variants() {
  static const std::map<std::string, Variant> variants = [] {
    std::map<std::string, Variant> all = {
        {"none", {RelabelKind::kNone, {}}},
        {"oracle", {RelabelKind::kOracle, {}}},
        // The instruction encoders side by side (agent.encoder): positional or word-order free.
        {"oracle-flat", {RelabelKind::kOracle, {"agent.encoder=\"flat\""}}},
        {"oracle-bag", {RelabelKind::kOracle, {"agent.encoder=\"bag\""}}},
        {"higher-flat", {RelabelKind::kHigher, {"agent.encoder=\"flat\""}}},
        {"higher-bag", {RelabelKind::kHigher, {"agent.encoder=\"bag\""}}},
        {"higher", {RelabelKind::kHigher, {}}},
        // The default without its dataset: the goal decoder learns from the agent's successes
        // alone; what the dataset adds is the difference to `higher`. (Not the paper's method,
        // which is higher-paper: this keeps every other addition of the default.)
        {"higher-scratch", {RelabelKind::kHigher, {"generator.start_from=\"\""}}},
        // Retrained on the agent's successes alone, without the dataset's pairs beside them.
        {"higher-no-rehearsal", {RelabelKind::kHigher, {"generator.rehearsal_share=0"}}},
        // The pretrained generator as it is: never retrained.
        {"higher-frozen", {RelabelKind::kHigher, {"generator.retrain_every=1000000000"}}},
        // The goal decoder with the paper's labelling: from scratch, the final state, the argmax
        // description, the generator's own text, none of the filters (the paper's decoder writes
        // text: that is higher-paper).
        {"higher-plain",
         {RelabelKind::kHigher,
          {"generator.start_from=\"\"", "generator.label_states=\"final\"", "generator.candidates=\"argmax\"", "generator.min_probability=0",
           "generator.checker_abstain=false", "generator.checker_reward=false", "generator.balance_kinds=false",
           "generator.require_parse=false", "generator.consistent_reward=false", "generator.describe_from=\"episode_start\"",
           "generator.label_successes=false", "generator.balance_label_kinds=false", "generator.describe_nothing=false",
           "generator.paraphrase=false"}}},
        // The earlier labelling: failures only, each state described from the episode's start.
        {"higher-episode-start",
         {RelabelKind::kHigher, {"generator.describe_from=\"episode_start\"", "generator.label_successes=false"}}},
        {"higher-failures-only", {RelabelKind::kHigher, {"generator.label_successes=false"}}},
        // A goal state described as "nothing achieved" gives way to a later state that was described.
        {"higher-redraw", {RelabelKind::kHigher, {"generator.redraw_goal_state=true"}}},
        {"higher-balance-labels", {RelabelKind::kHigher, {"generator.balance_label_kinds=true"}}},
        {"higher-sparse", {RelabelKind::kHigher, {"generator.consistent_reward=false"}}},
        // Each relabel in the one text the generator wrote (one phrasing per start state and goal).
        {"higher-one-text", {RelabelKind::kHigher, {"generator.paraphrase=false"}}},
        {"higher-any-text", {RelabelKind::kHigher, {"generator.require_parse=false"}}},
        {"higher-abstain", {RelabelKind::kHigher, {"generator.checker_abstain=true"}}},
        {"higher-reward", {RelabelKind::kHigher, {"generator.checker_reward=true"}}},
        {"higher-abstain-reward",
         {RelabelKind::kHigher, {"generator.checker_abstain=true", "generator.checker_reward=true"}}},
        {"higher-sample", {RelabelKind::kHigher, {"generator.candidates=\"sample\""}}},
        {"higher-balance", {RelabelKind::kHigher, {"generator.balance_kinds=true"}}},
        // One label per described state, the generator's best goal.
        {"higher-argmax", {RelabelKind::kHigher, {"generator.candidates=\"argmax\"", "generator.min_probability=0"}}},
        // The ladder's other additions removed from the default one at a time: only the final
        // state described; no colour permutation of the training pairs.
        {"higher-final-state", {RelabelKind::kHigher, {"generator.label_states=\"final\""}}},
        {"higher-no-colour-augment", {RelabelKind::kHigher, {"generator.augment_colours=false"}}},
    };
    // Without the grammar in the relabel path: the pretrained text decoder's own words, never
    // parsed or said again by the realizer, with the default's labelling and reward. (The
    // protocol still keeps held-out goals out, by the grammar's split rule.)
    all["higher-no-grammar"] = {
        RelabelKind::kHigher,
        {"generator.decoder=\"text\"", "generator.start_from=\"models/relation_generator_text\"",
         "generator.candidates=\"argmax\"", "generator.min_probability=0", "generator.require_parse=false",
         "generator.paraphrase=false"}};
    // The default with the pretrained text decoder in place of the goal decoder: its text is
    // still parsed and said again in a training phrasing (higher-no-grammar without those two).
    all["higher-text-decoder"] = all["higher-no-grammar"];
    all["higher-text-decoder"].overrides.insert(all["higher-text-decoder"].overrides.end(),
                                                {"generator.require_parse=true", "generator.paraphrase=true"});
    std::vector<std::string> climbed;
    for (const Rung& rung : LadderRungs()) {
      climbed.insert(climbed.end(), rung.adds.begin(), rung.adds.end());
      all[rung.name] = {RelabelKind::kHigher, climbed};
    }
    return all;
  }();
  return variants;
}

}  // namespace

std::string BenchCompareVariantNames() {
  std::string names;
  for (const auto& [name, variant] : Variants()) names += (names.empty() ? "" : ", ") + name;
  return names;
}

namespace {

// The metrics lines of one (variant, seed) run, trained unless --out holds it finished: each runs
// once, so two processes may share the work and a later call only gathers.
std::vector<nlohmann::json> FinishedRun(const BenchCompareOptions& command, const std::string& name, const Variant& variant,
                                        const ProjectConfig& config, uint64_t seed, const std::string& run) {
  // --generator replaces the start the config gives, not a start from scratch.
  const bool from_scratch = config.generator.start_from.empty();
  TrainOptions options = OptionsFromConfig(config, variant.relabel, from_scratch ? "" : command.generator);
  options.steps = command.steps;
  options.seed = seed;
  options.out = run;
  // A finished run is reused only when it was trained with this config (#37: a gamma=0.5 run
  // was reported as the gamma=0.7 one); another is trained again, and said so.
  std::vector<nlohmann::json> lines = ReadMetricsLines(run);
  if (!lines.empty() && lines.back()["env_steps"].get<int64_t>() >= command.steps) {
    std::string recorded;
    if (ReadFile(run + "/config.json", &recorded) && nlohmann::json::parse(recorded, nullptr, false) == RunConfigFile(options)) {
      return lines;
    }
    std::cerr << "bench compare: " << run << " was trained with another config; training it again\n";
  }
  std::filesystem::remove_all(run);
  TrainWithProgress(options, name + " seed " + std::to_string(seed));
  return ReadMetricsLines(run);
}

// One variant's figures over the seeds: held-out and held-out relation success (mean and 95%
// interval), wall time, first relabel, the relabels' precision per kind, and each run's; its runs
// are added to *page.
nlohmann::json VariantFigures(const BenchCompareOptions& command, const std::string& name, ReportOptions* page) {
  const Variant& variant = Variants().at(name);
  std::vector<std::string> overrides = command.overrides;
  overrides.insert(overrides.end(), variant.overrides.begin(), variant.overrides.end());
  const ProjectConfig config = LoadProjectConfig(command.config, overrides);
  std::vector<double> relation, heldout, wall, first_relabel;
  nlohmann::json runs = nlohmann::json::array();
  std::map<std::string, std::pair<double, double>> precision_by_kind;  // kind -> (correct, labels)
  double correct_all = 0, labels_all = 0;
  for (uint64_t seed : command.seeds) {
    const std::string run = command.out + "/" + name + "/seed" + std::to_string(seed);
    const std::vector<nlohmann::json> lines = FinishedRun(command, name, variant, config, seed, run);
    page->runs.push_back(run);
    const nlohmann::json& last = lines.back();
    relation.push_back(last["success_heldout_by_kind"].value("relation", 0.0));
    heldout.push_back(last["success_heldout"].get<double>());
    wall.push_back(last["wall_s"].get<double>());
    first_relabel.push_back(last.value("first_relabel_env_steps", -1.0));
    // Precision pooled over the whole run (every evaluation window's labels).
    for (const nlohmann::json& line : lines) {
      if (!line.contains("generator_precision_by_kind")) continue;
      for (const auto& [kind, value] : line["generator_precision_by_kind"].items()) {
        const double labels = line["generator_labels_by_kind"].value(kind, 0.0);
        precision_by_kind[kind].first += value.get<double>() * labels;
        precision_by_kind[kind].second += labels;
        correct_all += value.get<double>() * labels;
        labels_all += labels;
      }
    }
    runs.push_back({{"seed", seed},
                    {"run", run},
                    {"success_heldout_relation", relation.back()},
                    {"success_heldout", heldout.back()},
                    {"wall_s", wall.back()},
                    {"first_relabel_env_steps", first_relabel.back()}});
  }
  const auto [relation_mean, relation_half] = MeanInterval95(relation);
  const auto [heldout_mean, heldout_half] = MeanInterval95(heldout);
  nlohmann::json entry = {
      {"success_heldout_relation", {{"mean", relation_mean}, {"ci95", {relation_mean - relation_half, relation_mean + relation_half}}}},
      {"success_heldout", {{"mean", heldout_mean}, {"ci95", {heldout_mean - heldout_half, heldout_mean + heldout_half}}}},
      {"wall_s", MeanInterval95(wall).mean},
      {"first_relabel_env_steps", MeanInterval95(first_relabel).mean},
      {"runs", runs}};
  if (labels_all > 0) {
    entry["relabel_precision"] = correct_all / labels_all;
    for (const auto& [kind, figures] : precision_by_kind) {
      entry["relabel_precision_by_kind"][kind] = {{"precision", figures.first / std::max(1.0, figures.second)},
                                                  {"labels", figures.second}};
    }
  }
  return entry;
}

}  // namespace

int RunBenchCompare(const BenchCompareOptions& command) {
  for (const std::string& name : command.variants) {
    if (Variants().count(name) == 0) {
      throw std::runtime_error("bench compare: unknown variant \"" + name + "\" (known: " + BenchCompareVariantNames() + ")");
    }
  }
  nlohmann::json out = {{"env_steps", command.steps}, {"seeds", command.seeds}, {"variants", nlohmann::json::object()}};
  ReportOptions page;  // every run, for the page of them written at the end
  page.out = command.out + "/report";
  for (const std::string& name : command.variants) out["variants"][name] = VariantFigures(command, name, &page);
  // The headline: each variant's held-out relation success against oracle's.
  if (out["variants"].contains("oracle")) {
    const double oracle = out["variants"]["oracle"]["success_heldout_relation"]["mean"];
    for (auto& [name, entry] : out["variants"].items()) {
      entry["ratio_to_oracle"] = oracle > 0 ? entry["success_heldout_relation"]["mean"].get<double>() / oracle : 0.0;
    }
  }
  std::filesystem::create_directories(command.out);
  WriteFileAtomically(command.report.empty() ? command.out + "/compare.json" : command.report, out.dump(2) + "\n");
  std::cout << (command.json ? out.dump() : out.dump(2)) << "\n";

  // The runs' page: each variant's curves over its seeds, side by side. The figures above stand
  // without it, so a page that cannot be drawn (no gnuplot) is said and not an error.
  std::ostringstream progress;  // the page's "wrote" lines stay off stdout, which is the JSON's
  page.messages = &progress;
  try {
    RunReport(page);
    std::cerr << "bench compare: wrote " << page.out << "/index.html\n";
  } catch (const std::runtime_error& e) {
    std::cerr << "bench compare: no report page: " << e.what() << "\n";
  }
  return 0;
}

void AddBenchCommands(CLI::App* app, int* exit_code) {
  const auto bench = std::make_shared<BenchOptions>();
  CLI::App* bench_command = app->add_subcommand("bench", "Benchmarks that print JSON");
  bench_command->require_subcommand(1);
  CLI::App* random = bench_command->add_subcommand(
      "random", "Success of a uniformly random policy per goal kind (the difficulty guard)");
  AddConfig(random, &bench->config);
  AddBlocks(random, &bench->blocks, kBlocksHelp);
  random->add_option("--episodes", bench->episodes, "Episodes per goal kind")->check(CLI::Range(2, 10000000));
  AddSeed(random, &bench->seed, "Seed");
  random->add_flag("--json", bench->json, "One-line JSON");
  random->callback([=] { *exit_code = RunBenchRandom(*bench); });
  CLI::App* env = bench_command->add_subcommand("env", "Environment throughput against a bare mj_step loop");
  AddConfig(env, &bench->config);
  env->add_option("--seconds", bench->seconds, "Seconds per measured round")->check(CLI::Range(0.05, 600.0));
  env->add_option("--rounds", bench->rounds, "Alternating rounds (medians are reported)")->check(CLI::Range(1, 1000));
  AddSeed(env, &bench->seed, "Seed");
  env->add_flag("--json", bench->json, "One-line JSON");
  env->callback([=] { *exit_code = RunBenchEnv(*bench); });

  const auto learn = std::make_shared<BenchLearnOptions>();
  const auto all = std::make_shared<BenchAllOptions>();
  CLI::App* all_command = bench_command->add_subcommand(
      "all", "Throughput of each part against its raw limit, and of training serial and with the actor thread");
  AddConfig(all_command, &all->config);
  AddOverrides(all_command, &all->overrides);
  all_command->add_option("--seconds", all->seconds, "Seconds per round of the env loops")->check(CLI::Range(0.05, 600.0));
  all_command->add_option("--rounds", all->rounds, "Alternating rounds (medians are reported)")->check(CLI::Range(1, 1000));
  all_command->add_option("--train-steps", all->train_steps, "End to end: env steps per training run")
      ->check(CLI::Range(int64_t{100}, int64_t{100000000}));
  all_command->add_option("--train-rounds", all->train_rounds, "End to end: runs per mode")->check(CLI::Range(1, 100));
  AddSeed(all_command, &all->seed, "Seed");
  all_command->add_flag("--json", all->json, "One-line JSON");
  all_command->callback([=] { *exit_code = RunBenchAll(*all); });

  CLI::App* learn_command = bench_command->add_subcommand(
      "learn", "Oracle hindsight against no relabelling, same seed and budget (long: minutes)");
  AddConfig(learn_command, &learn->config);
  learn_command->add_option("--steps", learn->steps, "Environment steps per run")->check(CLI::Range(int64_t{100}, int64_t{100000000}));
  AddSeed(learn_command, &learn->seed, "Seed");
  learn_command->add_option("--out", learn->out, "Folder for the two runs");
  learn_command->add_flag("--json", learn->json, "One-line JSON");
  learn_command->callback([=] { *exit_code = RunBenchLearn(*learn); });

  const auto compare = std::make_shared<BenchCompareOptions>();
  CLI::App* compare_command = bench_command->add_subcommand(
      "compare", "Relabel sources and HIGhER variants over seeds at one budget (long); writes OUT/compare.json and OUT/report/index.html");
  AddConfig(compare_command, &compare->config);
  AddOverrides(compare_command, &compare->overrides);
  compare_command->add_option("--steps", compare->steps, "Environment steps per run")
      ->check(CLI::Range(int64_t{100}, int64_t{100000000}));
  compare_command->add_option("--seeds", compare->seeds, "Seeds (comma-separated)")->check(SeedText())->delimiter(',');
  compare_command->add_option("--variants", compare->variants,
                              BenchCompareVariantNames() + " (comma-separated)")
      ->delimiter(',');
  compare_command->add_option("--generator", compare->generator, "Start the higher variants from this generator directory instead of generator.start_from")
      ->check(CLI::ExistingDirectory);
  compare_command->add_option("--out", compare->out, "Folder of the runs and compare.json");
  compare_command->add_option("--report", compare->report, "Where the JSON report goes (default: OUT/compare.json)");
  compare_command->add_flag("--json", compare->json, "One-line JSON");
  compare_command->callback([=] { *exit_code = RunBenchCompare(*compare); });
  AddBenchMemoryCommand(bench_command, exit_code);
}

}  // namespace higher
