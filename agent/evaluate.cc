#include "agent/evaluate.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "base/text_util.h"
#include "envs/vec_env.h"

namespace higher {
namespace {

constexpr int kEvalEnvs = 16;          // environments stepped together
constexpr int kSceneAttempts = 1000;   // scenes tried per instruction before giving up

// A rate and its interval under `name` and `name`_ci95 for each index with episodes.
template <size_t N>
void AddBreakdown(const std::array<int, N>& episodes, const std::array<int, N>& successes,
                  const char* (*name_of)(int), const std::string& name, nlohmann::json* out) {
  nlohmann::json rates = nlohmann::json::object(), intervals = nlohmann::json::object(),
                 counts = nlohmann::json::object();
  for (size_t i = 0; i < N; ++i) {
    if (episodes[i] == 0) continue;
    const char* key = name_of(static_cast<int>(i));
    const Interval interval = Wilson95(successes[i], episodes[i]);
    rates[key] = static_cast<double>(successes[i]) / episodes[i];
    intervals[key] = {interval.low, interval.high};
    counts[key] = episodes[i];
  }
  (*out)[name] = rates;
  (*out)[name + "_ci95"] = intervals;
  (*out)["episodes_" + name] = counts;
}

const char* KindName(int kind) { return GoalKindName(static_cast<GoalKind>(kind)); }
const char* BlocksKey(int blocks) {
  static const char* const kKeys[kMaxBlocks + 1] = {"0", "1", "2", "3", "4", "5"};
  return kKeys[blocks];
}
const char* RelationKey(int relation) { return RelationName(static_cast<Relation>(relation)); }

}  // namespace

void EvalResult::Add(const EvalResult& other) {
  interrupted = interrupted || other.interrupted;
  episodes += other.episodes;
  successes += other.successes;
  for (int k = 0; k < kNumGoalKinds; ++k) {
    episodes_by_kind[k] += other.episodes_by_kind[k];
    successes_by_kind[k] += other.successes_by_kind[k];
  }
  for (int r = 0; r < kNumRelations; ++r) {
    episodes_by_relation[r] += other.episodes_by_relation[r];
    successes_by_relation[r] += other.successes_by_relation[r];
  }
  for (int n = 0; n <= kMaxBlocks; ++n) {
    episodes_by_blocks[n] += other.episodes_by_blocks[n];
    successes_by_blocks[n] += other.successes_by_blocks[n];
  }
  steps_of_successes += other.steps_of_successes;
}

nlohmann::json EvalResult::ToJson() const {
  const Interval interval = Wilson95(successes, episodes);
  nlohmann::json out = {{"success", success()},
                        {"success_ci95", {interval.low, interval.high}},
                        {"episodes", episodes},
                        {"mean_steps_to_success", mean_steps_to_success()}};
  AddBreakdown(episodes_by_kind, successes_by_kind, KindName, "by_kind", &out);
  AddBreakdown(episodes_by_relation, successes_by_relation, RelationKey, "by_relation", &out);
  if (std::count_if(episodes_by_blocks.begin(), episodes_by_blocks.end(), [](int e) { return e > 0; }) > 1) {
    AddBreakdown(episodes_by_blocks, successes_by_blocks, BlocksKey, "by_blocks", &out);
  }
  return out;
}

namespace {

// Opens episode `episode`'s scene in env i: a sampled task of the episode's kind in the seed's
// fixed scene, or the next given instruction in the first scene where it is open.
BlockWorld* OpenEpisodeScene(const EvalSpec& spec, const std::vector<GoalKind>& kinds, int episode, int i, float* observation,
                             VecEnv* envs, EvalEpisode* record) {
  BlockWorld* world = nullptr;
  if (spec.instructions.empty()) {
    record->seed = spec.seed_base + episode;
    world = &envs->Select(i, record->seed);  // the world of the seed's count
    world->mutable_sampler().SetOnlyKind(kinds[episode % kinds.size()]);
    world->Reset(record->seed, observation);
    std::mt19937_64 rng(record->seed);
    record->text = RealizeRandom(world->goal(), spec.phrasings, rng);
    return world;
  }
  const auto& [text, goal] = spec.instructions[episode % spec.instructions.size()];
  for (int attempt = 0;; ++attempt) {
    if (attempt == kSceneAttempts) {
      throw std::runtime_error(Quoted(text) + ": no scene among " + std::to_string(kSceneAttempts) +
                               " leaves it open (its blocks present and the goal not yet true)");
    }
    record->seed = spec.seed_base + static_cast<uint64_t>(episode) * kSceneAttempts + attempt;
    world = &envs->Reset(i, record->seed, observation);
    if (GoalOpen(world->oracle(), goal, world->State())) break;
  }
  world->SetGoal(goal);
  record->text = text;
  return world;
}

// A finished episode of `steps` pushes counted in *result, by kind, relation and block count.
void Tally(const EvalEpisode& record, int steps, EvalResult* result) {
  const Goal& goal = record.goal;
  const int success = record.success ? 1 : 0;
  result->episodes_by_kind[static_cast<int>(goal.kind)] += 1;
  result->successes_by_kind[static_cast<int>(goal.kind)] += success;
  if (goal.kind == GoalKind::kRelation) {
    result->episodes_by_relation[static_cast<int>(goal.relation)] += 1;
    result->successes_by_relation[static_cast<int>(goal.relation)] += success;
  }
  result->episodes_by_blocks[record.num_blocks] += 1;
  result->successes_by_blocks[record.num_blocks] += success;
  result->episodes += 1;
  result->successes += success;
  if (record.success) result->steps_of_successes += steps;
}

}  // namespace

EvalResult Evaluate(const Learner& learner, const std::shared_ptr<const WorldModel>& model, const Tokenizer& tokenizer,
                    const EvalSpec& spec, std::vector<EvalEpisode>* records) {
  return Evaluate(learner, WorldModels{model}, tokenizer, spec, records);
}

EvalResult Evaluate(const Learner& learner, const WorldModels& models, const Tokenizer& tokenizer, const EvalSpec& spec,
                    std::vector<EvalEpisode>* records) {
  // Sampled tasks come in equal shares of the kinds the config weights.
  std::vector<GoalKind> kinds;
  for (int k = 0; k < kNumGoalKinds; ++k) {
    if (models[0]->config().task_weights[k] > 0) kinds.push_back(static_cast<GoalKind>(k));
  }
  const int num_envs = std::max(1, std::min(kEvalEnvs, spec.episodes));
  VecEnv envs(models, num_envs, spec.goals);
  const int obs_size = envs.observation_size();  // a row: the largest count's observation
  const int token_length = tokenizer.max_length();
  std::vector<float> observations(num_envs * obs_size);
  std::vector<int32_t> tokens(num_envs * token_length), lengths(num_envs);
  std::vector<int> actions(num_envs), episode_of(num_envs, -1), observation_sizes(num_envs, obs_size);
  std::vector<EvalEpisode> episodes(spec.episodes);
  int started = 0, finished = 0;

  // Starts the next episode in env i, if any remain.
  auto start = [&](int i) {
    if (started >= spec.episodes) {
      episode_of[i] = -1;
      return;
    }
    const int episode = started++;
    EvalEpisode& record = episodes[episode];
    float* observation = observations.data() + i * obs_size;
    BlockWorld* world = OpenEpisodeScene(spec, kinds, episode, i, observation, &envs, &record);
    record.goal = world->goal();
    record.num_blocks = world->config().num_blocks;
    observation_sizes[i] = world->observation_size();
    lengths[i] = tokenizer.EncodePadded(record.text, tokens.data() + i * token_length);
    episode_of[i] = episode;
  };

  // Step every env greedily until each episode ends.
  EvalResult result;
  for (int i = 0; i < num_envs; ++i) start(i);
  while (finished < spec.episodes) {
    if (spec.stop != nullptr && spec.stop->load()) {
      result.interrupted = true;
      return result;
    }
    GreedyActionsByRow(learner, observations.data(), obs_size, observation_sizes.data(), tokens.data(), lengths.data(),
                       num_envs, token_length, actions.data());
    for (int i = 0; i < num_envs; ++i) {
      if (episode_of[i] < 0) continue;
      EvalEpisode& record = episodes[episode_of[i]];
      StepResult step;
      envs.env(i).Step(actions[i], observations.data() + i * obs_size, &step);
      record.actions.push_back(actions[i]);
      if (!step.terminated && !step.truncated) continue;
      record.success = step.terminated;
      Tally(record, envs.env(i).steps(), &result);
      ++finished;
      start(i);
    }
  }
  if (records != nullptr) *records = std::move(episodes);
  return result;
}

}  // namespace higher
