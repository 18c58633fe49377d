#include "agent/train.h"

#include <sys/resource.h>

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>
#include <deque>
#include <array>
#include <cmath>
#include <map>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "agent/checkpoint.h"
#include "agent/evaluate.h"
#include "agent/learner.h"
#include "agent/relabel.h"
#include "agent/replay.h"
#include "data/records.h"
#include "envs/file_util.h"
#include "envs/language.h"
#include "envs/vec_env.h"

namespace higher {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kRecentEpisodes = 200;               // window of the training success shown

std::string RngState(const std::mt19937_64& rng) {
  std::ostringstream out;
  out << rng;
  return out.str();
}

void SetRngState(const std::string& state, std::mt19937_64* rng) {
  std::istringstream in(state);
  in >> *rng;
}

double Epsilon(const AgentConfig& c, int64_t env_steps) {
  const double progress = std::min(1.0, static_cast<double>(env_steps) / c.epsilon_steps);
  return c.epsilon_start + (c.epsilon_end - c.epsilon_start) * progress;
}

// One helper thread that runs a job while the caller does other work; Wait() rethrows what the
// job threw. It runs with one compute thread, as the caller does.
class Helper {
 public:
  Helper()
      : thread_([this] {
          UseOneComputeThread();
          std::unique_lock<std::mutex> lock(mutex_);
          for (;;) {
            wake_.wait(lock, [this] { return job_ != nullptr || stop_; });
            if (stop_) return;
            lock.unlock();
            std::exception_ptr error;
            try {
              job_();
            } catch (...) {
              error = std::current_exception();
            }
            lock.lock();
            error_ = error;
            job_ = nullptr;
            done_.notify_all();
          }
        }) {}
  ~Helper() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  void Start(std::function<void()> job) {
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = std::move(job);
    wake_.notify_all();
  }
  // Waits for the job; rethrows its exception unless `quiet` (an unwinding caller).
  void Wait(bool quiet = false) {
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [this] { return job_ == nullptr; });
    if (error_ && !quiet) std::rethrow_exception(std::exchange(error_, nullptr));
    error_ = nullptr;
  }

 private:
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  std::function<void()> job_;
  std::exception_ptr error_;
  bool stop_ = false;
  std::thread thread_;  // last: starts once the rest exists
};

// The process's peak resident memory so far.
double PeakResidentMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // kilobytes on Linux
}

// Seconds spent in each part of the loop by this process (the parts overlap with an actor
// thread): where the time goes, for docs/performance.md.
struct PartTimes {
  double collect = 0, learn = 0, meet = 0, evaluate = 0, checkpoint = 0;
  nlohmann::json ToJson() const {
    return {{"collect", collect}, {"learn", learn}, {"meet", meet}, {"evaluate", evaluate}, {"checkpoint", checkpoint}};
  }
};

// Adds the seconds since construction to a counter when it goes out of scope.
class AddTime {
 public:
  explicit AddTime(double* total) : total_(total), start_(Clock::now()) {}
  ~AddTime() { *total_ += std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  double* total_;
  Clock::time_point start_;
};

// Runs a and b, on two threads when `helper` is given (b on it), else one after the other.
void RunBoth(Helper* helper, const std::function<void()>& a, const std::function<void()>& b) {
  if (helper == nullptr) {
    b();
    a();
    return;
  }
  helper->Start(b);
  try {
    a();
  } catch (...) {
    helper->Wait(/*quiet=*/true);
    throw;
  }
  helper->Wait();
}

// Draws a user-given goal that is open in the world's scene; false when none is.
bool PickGivenGoal(const std::vector<std::pair<std::string, Goal>>& instructions, BlockWorld* world,
                   std::mt19937_64& rng, std::string* text) {
  const WorldState state = world->State();
  std::vector<size_t> open;
  for (size_t i = 0; i < instructions.size(); ++i) {
    if (GoalOpen(world->oracle(), instructions[i].second, state)) open.push_back(i);
  }
  if (open.empty()) return false;
  const size_t chosen = open[std::uniform_int_distribution<size_t>(0, open.size() - 1)(rng)];
  world->SetGoal(instructions[chosen].second);
  *text = instructions[chosen].first;
  return true;
}

}  // namespace

std::vector<nlohmann::json> ReadMetricsLines(const std::string& run) {
  const std::string path = run + "/metrics.jsonl";
  std::ifstream in(path);
  std::vector<nlohmann::json> lines;
  int number = 0;
  for (std::string line; std::getline(in, line);) {
    ++number;
    if (line.empty()) continue;
    try {
      lines.push_back(nlohmann::json::parse(line));
    } catch (const nlohmann::json::parse_error& e) {
      throw std::runtime_error(path + ":" + std::to_string(number) + ": not JSON (" + e.what() + ")");
    }
  }
  return lines;
}

std::vector<std::pair<std::string, Goal>> ReadInstructionFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open instruction file");
  std::vector<std::pair<std::string, Goal>> instructions;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (NormalizeText(line).empty() || line.find_first_not_of(" \t") == line.find('#')) continue;
    const ParseResult parsed = Parse(line);
    if (!parsed.ok) throw std::runtime_error(path + ":" + std::to_string(line_number) + ": " + parsed.error.message);
    instructions.emplace_back(line, parsed.goal);
  }
  if (instructions.empty()) throw std::runtime_error(path + ": no instructions");
  return instructions;
}

nlohmann::json Train(const TrainOptions& options) {
  const auto start_time = Clock::now();
  UseOneComputeThread();
  const AgentConfig& c = options.agent;
  if (options.resume && !std::filesystem::is_directory(options.out)) {
    throw std::runtime_error("--resume: " + options.out + " does not exist (start without --resume for a new run)");
  }
  std::filesystem::create_directories(options.out);
  // One process per run directory: a second one is refused before it reads or writes anything.
  const DirectoryLock lock(options.out);
  // Temporaries of writes a killed process never finished (their targets are intact).
  RemoveStaleTemporaries(options.out);
  const std::string checkpoint_path = options.out + "/checkpoint.bin";
  const std::string metrics_path = options.out + "/metrics.jsonl";
  if (!options.resume && std::filesystem::exists(checkpoint_path)) {
    throw std::runtime_error(options.out + " already holds a run; pass --resume to continue it or pick another --out");
  }
  if (options.resume && !std::filesystem::exists(checkpoint_path)) {
    throw std::runtime_error("--resume: " + checkpoint_path +
                             " does not exist, so there is nothing to continue (start without --resume for a new run)");
  }

  // The world, the tokenizer (trained from the grammar, or the checkpoint's), the learner.
  auto model = std::make_shared<const WorldModel>(options.env);
  std::map<std::string, std::string> sections;
  if (options.resume) sections = ReadCheckpoint(checkpoint_path);
  const Tokenizer tokenizer = options.resume ? Tokenizer::FromBytes(RequireSection(sections, "tokenizer", checkpoint_path), options.tokenizer.max_length)
                                       : Tokenizer::Train(GrammarCorpus(), options.tokenizer);
  const int token_length = tokenizer.max_length();
  VecEnv envs(model, c.num_envs, GoalSplit::kTrain, c.env_threads);
  const int obs_size = envs.observation_size();
  Learner learner(c, obs_size, envs.num_actions(), tokenizer.vocab_size(), token_length, options.seed,
                  ColourTokenIds(tokenizer));
  // With an actor thread: the helper that runs it, and the actor's copy of the network.
  std::unique_ptr<Helper> helper;
  std::unique_ptr<Learner> actor_copy;
  if (c.actor_thread) {
    helper = std::make_unique<Helper>();
    actor_copy = std::make_unique<Learner>(c, obs_size, envs.num_actions(), tokenizer.vocab_size(), token_length,
                                           options.seed, ColourTokenIds(tokenizer));
  }
  Learner* actor = actor_copy ? actor_copy.get() : &learner;
  ReplayBuffer replay(c.replay_capacity, obs_size, token_length);
  const InstructionTable table(tokenizer, PhrasingSplit::kTrain);
  OracleRelabel oracle_relabel(options.env, table, c.balance_relabel_kinds);
  RelabelSource* source = nullptr;
  std::unique_ptr<RelabelSource> learned_source;
  if (options.relabel == RelabelKind::kOracle) source = &oracle_relabel;
  if (options.relabel == RelabelKind::kHigher) {
    if (!options.make_learned_source) throw std::logic_error("--relabel higher: no learned relabel source was given");
    learned_source = options.make_learned_source(tokenizer, replay, options.seed);
    source = learned_source.get();
  }
  const char* relabel_name = options.relabel == RelabelKind::kNone     ? "none"
                             : options.relabel == RelabelKind::kOracle ? "oracle"
                                                                       : "higher";
  const SampleOptions sample = SampleOptionsFor(c);

  // Telemetry of a learned source: the oracle judges each description it issued (achieved at
  // the described state and not at the state it describes from). Only measured, never fed back.
  const Oracle judge(options.env);
  std::array<int64_t, kNumVerdictKinds> judged{}, correct{};  // by verdict kind of the text
  std::vector<IssuedLabel> issued;
  // (On the actor's thread: it reads the buffer while the learner samples it; neither writes.)
  auto describe_stored = [&](int64_t id) {
    if (source == nullptr || !replay.Valid(id)) return;
    source->OnEpisodeStored(replay.Episode(id));
    issued.clear();
    source->TakeIssued(&issued);
    for (const IssuedLabel& label : issued) {
      if (!replay.Valid(label.episode)) continue;
      const EpisodeView episode = replay.Episode(label.episode);
      const DescriptionVerdict verdict =
          JudgeDescription(judge, tokenizer.Decode(label.tokens.data(), static_cast<int>(label.tokens.size())),
                           episode.state(label.from_state), episode.state(label.state), options.env.num_blocks);
      judged[verdict.kind] += 1;
      correct[verdict.kind] += verdict.achieved;
    }
  };

  // The run's config sections, as config.json and every checkpoint carry them.
  const nlohmann::json run_config = {{"env", EnvConfigToJson(options.env)},
                                     {"agent", AgentConfigToJson(c)},
                                     {"tokenizer", TokenizerConfigToJson(options.tokenizer)}};

  // Counters and random state, fresh or restored. The actor and the learner draw from streams
  // of their own, so that running them on two threads changes nothing.
  std::mt19937_64 learner_rng(options.seed * 0x9E3779B97F4A7C15ULL + 17);
  std::mt19937_64 actor_rng(options.seed * 0x9E3779B97F4A7C15ULL + 29);
  std::vector<int64_t> stored_ids;  // episodes added at the last meeting, to be described
  int64_t env_steps = 0, episodes = 0, nonfinite = 0, nonfinite_in_a_row = 0;
  double owed_updates = 0, wall_before = 0;
  int64_t first_relabel_step = -1;  // env steps at the first batch with a relabelled row
  bool evaluation_due = false;      // a stop cut the evaluation at env_steps short: it runs first on resume
  std::vector<std::string> metric_lines;
  if (options.resume) {
    const nlohmann::json meta = nlohmann::json::parse(RequireSection(sections, "meta", checkpoint_path));
    if (!meta.contains("actor_rng") || !meta.contains("stored_ids")) {
      throw std::runtime_error(checkpoint_path + ": made before training had an actor thread (no actor_rng); "
                                                 "it cannot be resumed: start a new run");
    }
    learner.Deserialize(RequireSection(sections, "learner", checkpoint_path));
    if (actor != &learner) actor->CopyOnlineFrom(learner);
    replay.Deserialize(RequireSection(sections, "replay", checkpoint_path));
    SetRngState(meta.at("rng"), &learner_rng);
    SetRngState(meta.at("actor_rng"), &actor_rng);
    stored_ids = meta.at("stored_ids").get<std::vector<int64_t>>();
    env_steps = meta.at("env_steps");
    episodes = meta.at("episodes");
    nonfinite = meta.at("nonfinite_updates");
    owed_updates = meta.at("owed_updates");
    wall_before = meta.at("wall_s");
    first_relabel_step = meta.value("first_relabel_env_steps", int64_t{-1});
    evaluation_due = meta.value("evaluation_due", false);
    if (source != nullptr && sections.count("relabel") > 0) source->Deserialize(sections.at("relabel"));
    if (source != nullptr) source->Publish();
    if (options.steps <= env_steps && !evaluation_due) {
      throw std::runtime_error("--resume --steps " + std::to_string(options.steps) + ": " + options.out +
                               " is already at " + std::to_string(env_steps) + " env steps; give more steps to continue");
    }
    // Evaluations after the checkpoint (a killed run wrote them) are done again, so their lines go.
    int dropped = 0;
    for (const nlohmann::json& line : ReadMetricsLines(options.out)) {
      if (line.value("env_steps", int64_t{0}) <= env_steps) {
        metric_lines.push_back(line.dump());
      } else {
        ++dropped;
      }
    }
    if (dropped > 0 && options.on_message) {
      options.on_message(std::to_string(dropped) + " line" + (dropped == 1 ? "" : "s") + " of " + metrics_path +
                         " came after the checkpoint (at " + std::to_string(env_steps) +
                         " env steps) and " + (dropped == 1 ? "is" : "are") + " dropped: evaluations run again");
    }
    sections.clear();  // restored: the replay section alone can be hundreds of MB
  } else {
    // Datasets go into the replay buffer before the first step.
    for (const std::string& path : options.datasets) {
      RecordReader reader(path, false);
      Record record;
      std::vector<int32_t> tokens(token_length);
      while (reader.Next(&record)) {
        if (record.kind != Record::Kind::kEpisode || record.episode.steps() == 0) continue;
        const EpisodeRecord& e = record.episode;
        if (e.num_blocks != options.env.num_blocks) {
          throw std::runtime_error(path + ":" + std::to_string(reader.line()) + ": episode has " +
                                   std::to_string(e.num_blocks) + " blocks, the config " +
                                   std::to_string(options.env.num_blocks));
        }
        const int count = tokenizer.EncodePadded(e.instruction, tokens.data());
        std::vector<float> rewards(e.steps(), 0.0f);
        if (e.success) rewards.back() = 1.0f;
        describe_stored(replay.Add(e.states.data(), e.steps(), e.actions.data(), rewards.data(), e.success,
                                   tokens.data(), count));
      }
    }
    if (source != nullptr) source->Publish();
    nlohmann::json config = run_config;
    config.update(options.extra_config);
    WriteFileAtomically(options.out + "/config.json", config.dump(2) + "\n");
    tokenizer.Save(options.out + "/tokenizer.model");
  }
  if (options.offline && replay.transitions() == 0) {
    throw std::runtime_error("--offline needs --dataset with at least one episode");
  }

  // Per-env episode under way: states, actions, rewards, instruction.
  const int n = c.num_envs;
  std::vector<float> observations(n * obs_size), next_observations(n * obs_size);
  std::vector<std::vector<float>> states(n), rewards(n);
  std::vector<std::vector<int>> actions(n);
  std::vector<int32_t> tokens(n * token_length), lengths(n);
  std::vector<int> chosen(n);
  std::vector<StepResult> results(n);
  // Episodes the actor finished since the last meeting, added to the buffer there.
  struct Finished {
    std::vector<float> states, rewards;
    std::vector<int> actions;
    std::vector<int32_t> tokens;
    bool terminated = false;
  };
  std::vector<Finished> finished;
  auto begin_episode = [&](int i) {
    // New scene and task (or a given instruction) from a seed derived from the episode count.
    BlockWorld& world = envs.env(i);
    std::string text;
    for (int attempt = 0;; ++attempt) {
      world.Reset(options.seed * 1000003ULL + static_cast<uint64_t>(episodes++) * 7919ULL + attempt,
                  observations.data() + i * obs_size);
      if (options.instructions.empty()) {
        text = RealizeRandom(world.goal(), PhrasingSplit::kTrain, actor_rng);
        break;
      }
      if (PickGivenGoal(options.instructions, &world, actor_rng, &text)) break;
      if (attempt > 1000) throw std::runtime_error("no scene leaves any of the given instructions open");
    }
    lengths[i] = tokenizer.EncodePadded(text, tokens.data() + i * token_length);
    states[i].assign(observations.begin() + i * obs_size, observations.begin() + (i + 1) * obs_size);
    actions[i].clear();
    rewards[i].clear();
  };
  if (!options.offline) {
    for (int i = 0; i < n; ++i) begin_episode(i);
  }

  // Metrics accumulated between evaluations.
  double loss_sum = 0, q_sum = 0;
  int64_t update_count = 0, relabelled = 0, sampled = 0;
  std::deque<int> recent;  // outcomes of the last collected episodes
  auto recent_success = [&]() {
    double sum = 0;
    for (int success : recent) sum += success;
    return recent.empty() ? 0.0 : sum / recent.size();
  };
  Batch batch;
  PartTimes times;
  auto learn = [&](double updates) {
    AddTime timed(&times.learn);
    owed_updates += updates;
    if (replay.transitions() < c.learning_starts) return;
    while (owed_updates >= 1) {
      owed_updates -= 1;
      replay.Sample(sample, source, learner_rng, &batch);
      const UpdateStats stats = learner.Update(batch);
      if (!stats.finite) {
        ++nonfinite;
        if (++nonfinite_in_a_row >= c.max_nonfinite_in_a_row) {
          throw std::runtime_error(std::to_string(nonfinite_in_a_row) + " updates in a row had a non-finite loss or Q (at " +
                                   std::to_string(env_steps) + " env steps; agent.max_nonfinite_in_a_row is " +
                                   std::to_string(c.max_nonfinite_in_a_row) +
                                   "): lower agent.learning_rate or check the rewards; the last checkpoint is intact");
        }
        continue;
      }
      nonfinite_in_a_row = 0;
      loss_sum += stats.loss;
      q_sum += stats.mean_q;
      ++update_count;
      relabelled += batch.relabelled;
      if (batch.relabelled > 0 && first_relabel_step < 0) first_relabel_step = env_steps;
      sampled += batch.size;
    }
  };

  // Checkpoint: everything needed to resume or to act, in one file with a checksum.
  auto save_checkpoint = [&](double wall) {
    const nlohmann::json meta = {{"format", "higher.checkpoint/1"},
                                 {"env_steps", env_steps},
                                 {"episodes", episodes},
                                 {"nonfinite_updates", nonfinite},
                                 {"owed_updates", owed_updates},
                                 {"wall_s", wall},
                                 {"seed", options.seed},
                                 {"relabel", relabel_name},
                                 {"first_relabel_env_steps", first_relabel_step},
                                 {"rng", RngState(learner_rng)},
                                 {"actor_rng", RngState(actor_rng)},
                                 {"stored_ids", stored_ids},
                                 {"evaluation_due", evaluation_due},
                                 {"config", run_config}};
    CheckpointSections checkpoint = {{"meta", meta.dump()},
                                     {"tokenizer", tokenizer.bytes()},
                                     {"learner", learner.Serialize()},
                                     {"replay", replay.Serialize()}};
    if (source != nullptr) {
      std::string relabel_state = source->Serialize();
      if (!relabel_state.empty()) checkpoint.emplace_back("relabel", std::move(relabel_state));
    }
    WriteCheckpoint(checkpoint_path, checkpoint);
    if (source != nullptr) source->Export(options.out);
  };

  auto evaluate_and_save = [&]() {
    // Greedy evaluation on the three splits, each in two halves of its episodes: the second
    // on the helper with the actor's copy of the network (the same weights by now).
    auto evaluate = [&](GoalSplit goals, PhrasingSplit phrasings) {
      EvalSpec first, second;
      first.goals = second.goals = goals;
      first.phrasings = second.phrasings = phrasings;
      first.stop = second.stop = options.stop;
      first.episodes = c.eval_episodes / 2;
      second.episodes = c.eval_episodes - first.episodes;
      second.seed_base = first.seed_base + first.episodes;
      EvalResult result, other;
      RunBoth(
          helper.get(), [&] { if (first.episodes > 0) result = Evaluate(learner, model, tokenizer, first); },
          [&] { other = Evaluate(*actor, model, tokenizer, second); });
      result.Add(other);
      return result;
    };
    EvalResult train, heldout, phrasings;
    {
      AddTime timed(&times.evaluate);
      train = evaluate(GoalSplit::kTrain, PhrasingSplit::kTrain);
      heldout = evaluate(GoalSplit::kHeldout, PhrasingSplit::kTrain);
      phrasings = evaluate(GoalSplit::kTrain, PhrasingSplit::kHeldout);
    }
    // Stopped part-way (Ctrl-C): no line; the caller checkpoints a run that owes this evaluation.
    if (train.interrupted || heldout.interrupted || phrasings.interrupted) return nlohmann::json{{"interrupted", true}};
    const double wall = wall_before + std::chrono::duration<double>(Clock::now() - start_time).count();
    const nlohmann::json heldout_json = heldout.ToJson();
    nlohmann::json line = {
        {"env_steps", env_steps},
        {"updates", learner.updates()},
        {"episodes", episodes},
        {"wall_s", wall},
        {"success_train", train.success()},
        {"success_train_by_kind", train.ToJson()["by_kind"]},
        {"success_heldout", heldout.success()},
        {"success_heldout_by_kind", heldout_json["by_kind"]},
        {"success_heldout_by_relation", heldout_json["by_relation"]},
        {"success_heldout_phrasings", phrasings.success()},
        {"success_heldout_phrasings_by_kind", phrasings.ToJson()["by_kind"]},
        {"training_success_recent", recent_success()},
        {"loss", update_count > 0 ? loss_sum / update_count : 0.0},
        {"mean_q", update_count > 0 ? q_sum / update_count : 0.0},
        {"epsilon", Epsilon(c, env_steps)},
        {"relabel", relabel_name},
        {"relabel_share", sampled > 0 ? static_cast<double>(relabelled) / sampled : 0.0},
        {"first_relabel_env_steps", first_relabel_step},
        {"nonfinite_updates", nonfinite},
        {"replay_transitions", replay.transitions()},
        {"time_s", times.ToJson()},
        {"peak_rss_mb", PeakResidentMegabytes()},
    };
    if (learned_source != nullptr) {
      // The source's own figures, and the oracle's judgement of what it issued since the last line.
      line.update(learned_source->Stats());
      int64_t all_judged = 0, all_correct = 0;
      nlohmann::json precision_by_kind = nlohmann::json::object(), labels_by_kind = nlohmann::json::object();
      for (int k = 0; k < kNumVerdictKinds; ++k) {
        all_judged += judged[k];
        all_correct += correct[k];
        if (judged[k] == 0) continue;
        precision_by_kind[VerdictKindName(k)] = static_cast<double>(correct[k]) / judged[k];
        labels_by_kind[VerdictKindName(k)] = judged[k];
      }
      line["generator_labels"] = all_judged;
      line["generator_precision"] = all_judged > 0 ? static_cast<double>(all_correct) / all_judged : 0.0;
      line["generator_precision_by_kind"] = precision_by_kind;
      line["generator_labels_by_kind"] = labels_by_kind;
      judged.fill(0);
      correct.fill(0);
    }
    loss_sum = q_sum = 0;
    update_count = relabelled = sampled = 0;
    evaluation_due = false;
    metric_lines.push_back(line.dump());
    std::string metrics;
    for (const std::string& l : metric_lines) metrics += l + "\n";
    WriteFileAtomically(metrics_path, metrics);

    {
      AddTime timed(&times.checkpoint);
      save_checkpoint(wall);
    }
    return line;
  };

  // The actor's step: describe the episodes stored at the last meeting, act (greedy on the
  // actor's network, or at random), step the envs, record, stage finished episodes.
  std::uniform_real_distribution<double> unit(0, 1);
  std::uniform_int_distribution<int> random_action(0, envs.num_actions() - 1);
  auto collect = [&] {
    AddTime timed(&times.collect);
    if (source != nullptr) source->Work();
    for (const int64_t id : stored_ids) describe_stored(id);
    stored_ids.clear();
    const double epsilon = Epsilon(c, env_steps);
    actor->GreedyActions(observations.data(), tokens.data(), lengths.data(), n, token_length, chosen.data());
    for (int i = 0; i < n; ++i) {
      if (unit(actor_rng) < epsilon) chosen[i] = random_action(actor_rng);
    }
    envs.Step(chosen.data(), next_observations.data(), results.data());
    for (int i = 0; i < n; ++i) {
      const float* next = next_observations.data() + i * obs_size;
      states[i].insert(states[i].end(), next, next + obs_size);
      actions[i].push_back(chosen[i]);
      rewards[i].push_back(results[i].reward);
      std::copy(next, next + obs_size, observations.data() + i * obs_size);
      if (!results[i].terminated && !results[i].truncated) continue;
      finished.push_back({std::move(states[i]), std::move(rewards[i]), std::move(actions[i]),
                          std::vector<int32_t>(tokens.begin() + i * token_length, tokens.begin() + i * token_length + lengths[i]),
                          results[i].terminated});
      recent.push_back(results[i].terminated ? 1 : 0);
      if (recent.size() > kRecentEpisodes) recent.pop_front();
      begin_episode(i);
    }
  };

  // The loop: the actor's step beside the learner's updates, then the two meet: finished
  // episodes enter the buffer, new labels are published, the actor's network is refreshed.
  nlohmann::json last;
  auto wall_now = [&] { return wall_before + std::chrono::duration<double>(Clock::now() - start_time).count(); };
  // A stop (Ctrl-C): a checkpoint at once, from which --resume continues.
  auto interrupted = [&] {
    save_checkpoint(wall_now());
    return nlohmann::json{{"interrupted", true}, {"env_steps", env_steps}};
  };
  // An evaluation with its metrics line and checkpoint; false when a stop cut it short, which
  // leaves it owed (the resumed run evaluates first).
  auto run_evaluation = [&] {
    const nlohmann::json line = evaluate_and_save();
    if (line.contains("interrupted")) {
      evaluation_due = true;
      return false;
    }
    last = line;
    if (options.on_eval) options.on_eval(line);
    return true;
  };
  if (evaluation_due && !run_evaluation()) return interrupted();
  int64_t next_eval = (env_steps / c.eval_every + 1) * c.eval_every;
  while (env_steps < options.steps) {
    const double updates = static_cast<double>(n) * c.updates_per_step;
    if (options.offline) {
      learn(updates);
    } else {
      RunBoth(helper.get(), [&] { learn(updates); }, collect);
      AddTime timed(&times.meet);
      for (const Finished& e : finished) {
        stored_ids.push_back(replay.Add(e.states.data(), static_cast<int>(e.actions.size()), e.actions.data(),
                                        e.rewards.data(), e.terminated, e.tokens.data(),
                                        static_cast<int>(e.tokens.size())));
      }
      finished.clear();
      if (source != nullptr) source->Publish();
      if (actor != &learner) actor->CopyOnlineFrom(learner);
    }
    env_steps += n;
    if (env_steps >= next_eval || env_steps >= options.steps) {
      if (!run_evaluation()) return interrupted();
      next_eval += c.eval_every;
    }
    if (options.on_step) options.on_step(env_steps, recent_success());
    if (options.stop != nullptr && options.stop->load()) return interrupted();
  }
  return last;
}

}  // namespace higher
