#include <algorithm>
#include <chrono>
#include <memory>
#include <vector>

#include "data/dataset_tools.h"
#include "envs/expert.h"

namespace higher {
namespace {

// SplitMix64: decorrelated per-episode seeds from (seed, index).
uint64_t EpisodeSeed(uint64_t seed, uint64_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ULL + index + 0x632BE59BD9B4E019ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// The achieved goals of the first preferred kind that has any; all of them without one.
std::vector<Goal> PreferredGoals(const std::vector<Goal>& achieved, const std::vector<GoalKind>& prefer) {
  for (GoalKind kind : prefer) {
    std::vector<Goal> of_kind;
    for (const Goal& goal : achieved) {
      if (goal.kind == kind) of_kind.push_back(goal);
    }
    if (!of_kind.empty()) return of_kind;
  }
  return achieved;
}

// The episode of the seed's scene and task, its wording drawn from rng, rolled out until the
// goal holds or the step limit (unlabelled: the step limit, as there is no goal to hold); with
// spans, the oracle's view of each state in *world_states. Returns the start state.
WorldState RollOutEpisode(BlockWorld& world, const ExpertPolicy& expert, const EnvConfig& config,
                          const GenerateOptions& options, uint64_t seed, std::mt19937_64& rng, EpisodeRecord* episode,
                          std::vector<WorldState>* world_states) {
  const int size = world.observation_size();
  episode->states.resize(size);
  world.Reset(seed, episode->states.data());
  episode->num_blocks = world.config().num_blocks;
  const WorldState start = world.State();
  episode->colors.assign(start.colors.begin(), start.colors.begin() + episode->num_blocks);
  episode->seed = seed;
  episode->goal = world.goal();
  episode->instruction = RealizeRandom(world.goal(), options.phrasing, rng);
  episode->actions.clear();
  std::uniform_int_distribution<int> random_action(0, world.num_actions() - 1);
  StepResult result;
  if (options.spans) world_states->assign(1, start);
  do {
    const int action = options.policy == DataPolicy::kExpert ? expert.Act(world.State(), world.goal())
                                                             : random_action(rng);
    episode->actions.push_back(action);
    episode->states.resize(episode->states.size() + size);
    world.Step(action, episode->states.data() + episode->states.size() - size, &result);
    if (options.spans) world_states->push_back(world.State());
  } while (options.unlabelled ? episode->steps() < config.max_steps : !result.terminated && !result.truncated);
  episode->success = result.terminated && !options.unlabelled;
  return start;
}

// The episode's record, written to *out: the episode itself, or a pair of its states naming a
// goal achieved between them in a random phrasing (a random span's; or the whole episode's, its
// own instruction when it succeeded). Returns the records written, 0 or 1.
int WriteRecord(const GenerateOptions& options, const Oracle& oracle, const EpisodeRecord& episode,
                const std::vector<Goal>& achieved, const std::vector<WorldState>& world_states, std::mt19937_64& rng,
                AtomicFile* out) {
  const int size = ObservationSize(episode.num_blocks);
  auto pair_of = [&](int from, int to) {
    PairRecord pair;
    pair.num_blocks = episode.num_blocks;
    pair.start_state.assign(episode.state(from), episode.state(from) + size);
    pair.end_state.assign(episode.state(to), episode.state(to) + size);
    return pair;
  };
  auto name_one_of = [&](const std::vector<Goal>& goals, PairRecord* pair) {
    pair->goal = goals[std::uniform_int_distribution<size_t>(0, goals.size() - 1)(rng)];
    pair->instruction = RealizeRandom(*pair->goal, options.phrasing, rng);
  };
  if (!options.pairs) {
    out->Write(EpisodeToJson(episode, options.form) + "\n");
    return 1;
  }
  if (options.spans) {
    // A span (from, to) drawn uniformly, and a goal achieved over it, or nothing.
    const int steps = episode.steps();
    const int from = std::uniform_int_distribution<int>(0, steps - 1)(rng);
    const int to = std::uniform_int_distribution<int>(from + 1, steps)(rng);
    const std::vector<Goal> preferred = PreferredGoals(oracle.Achieved(world_states[from], world_states[to]), options.prefer);
    PairRecord pair = pair_of(from, to);
    if (!preferred.empty()) name_one_of(preferred, &pair);
    out->Write(PairToJson(pair, options.form) + "\n");
    return 1;
  }
  if (!episode.success && achieved.empty()) return 0;
  // The episode's own instruction when it succeeded, else one achieved goal.
  PairRecord pair = pair_of(0, episode.steps());
  const std::vector<Goal> preferred = PreferredGoals(achieved, options.prefer);
  const bool own_goal_preferred = std::find(preferred.begin(), preferred.end(), episode.goal) != preferred.end();
  if (episode.success && (options.prefer.empty() || own_goal_preferred)) {
    pair.instruction = episode.instruction;
    pair.goal = episode.goal;
  } else {
    name_one_of(preferred, &pair);
  }
  out->Write(PairToJson(pair, options.form) + "\n");
  return 1;
}

}  // namespace

GenerateSummary GenerateDataset(const EnvConfig& config, const GenerateOptions& options,
                                AtomicFile* out, const std::function<void(int64_t)>& progress) {
  const auto start_time = std::chrono::steady_clock::now();
  // A world and an expert per block count: a mixed config's episodes draw theirs from the seed.
  const WorldModels models = MakeWorldModels(config);
  std::vector<std::unique_ptr<BlockWorld>> worlds;
  std::vector<std::unique_ptr<ExpertPolicy>> experts;
  for (const auto& model : models) {
    worlds.push_back(std::make_unique<BlockWorld>(model, options.split));
    experts.push_back(std::make_unique<ExpertPolicy>(*model));
  }
  GenerateSummary summary;

  EpisodeRecord episode;
  std::vector<WorldState> world_states;  // with spans: the oracle's view of each state
  for (int64_t index = 0; index < options.episodes; ++index) {
    // Scene, task, its wording and the rollout, all from the episode's own seed.
    const uint64_t seed = EpisodeSeed(options.seed, index);
    const int model = ModelForEpisode(models, seed);
    BlockWorld& world = *worlds[model];
    std::mt19937_64 rng(seed);
    const WorldState start = RollOutEpisode(world, *experts[model], config, options, seed, rng, &episode, &world_states);
    // What it achieved; an unlabelled episode keeps none of it.
    const std::vector<Goal> achieved = world.oracle().Achieved(start, world.State());
    episode.achieved.clear();
    for (const Goal& goal : achieved) episode.achieved.push_back(Describe(goal));
    ++summary.episodes;
    summary.successes += episode.success ? 1 : 0;
    if (options.unlabelled) {
      episode.instruction.clear();
      episode.goal.reset();
      episode.achieved.clear();
    }
    // Its record.
    summary.records += WriteRecord(options, world.oracle(), episode, achieved, world_states, rng, out);
    if (progress) progress(index + 1);
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return summary;
}

}  // namespace higher
