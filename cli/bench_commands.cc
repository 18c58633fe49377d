// higher bench random | env: figures printed as JSON, measured in one run.
#include <algorithm>
#include <chrono>
#include <iostream>
#include <thread>
#include <vector>

#include "cli/commands.h"
#include "cli/config_file.h"
#include "envs/block_world.h"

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
  const EnvConfig config = LoadProjectConfig(options.config).env;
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

int RunBenchEnv(const BenchOptions& options) {
  const EnvConfig config = LoadProjectConfig(options.config).env;
  if (config.action_mode != ActionMode::kDiscretePush) {
    std::cerr << "higher: bench env measures the push mode; set env.action_mode to \"push\"\n";
    return 2;
  }
  auto model = std::make_shared<const WorldModel>(config);
  const mjModel* m = model->model();
  BlockWorld world(model);
  std::vector<float> observation(world.observation_size());
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> action(0, world.num_actions() - 1);
  uint64_t episode = options.seed;
  world.Reset(episode++, observation.data());

  // The raw limit replays the same episodes as a bare mj_step loop: restore the episode's
  // start, place the pusher, step the servo pattern; no observations, oracle or task sampling.
  mjData* raw = mj_makeData(m);
  const double range = config.table_size / 2 + config.push_gap;

  // Alternate rounds of the two loops so that machine noise hits both alike.
  std::vector<double> agent_rates, physics_rates, raw_rates;
  for (int round = 0; round < options.rounds; ++round) {
    // The environment: random pushes, resets included; record each episode's start and actions.
    std::vector<std::vector<mjtNum>> starts = {{world.data()->qpos, world.data()->qpos + m->nq}};
    std::vector<std::vector<int>> actions(1);
    long pushes = 0, physics_steps = 0;
    auto start = Clock::now();
    while (Seconds(start) < options.seconds) {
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
  const nlohmann::json out = {
      {"agent_steps_per_s", Median(agent_rates)},
      {"physics_steps_per_s", physics},
      {"raw_physics_steps_per_s", bare},
      {"overhead_ratio", physics / bare},
      {"rounds", options.rounds},
      {"seconds_per_round", options.seconds},
      {"threads", 1},
  };
  std::cout << (options.json ? out.dump() : out.dump(2)) << "\n";
  return 0;
}

}  // namespace higher
