#include "agent/training_run.h"

#include <pthread.h>
#include <sys/resource.h>

#include <algorithm>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>

#include "agent/distributed.h"
#include "agent/rank_agreement.h"
#include "agent/run_directory.h"
#include "agent/trained_agent.h"
#include "data/records.h"
#include "envs/language.h"

namespace higher {

using Clock = std::chrono::steady_clock;

namespace {

constexpr int kRecentEpisodes = 200;  // window of the training success shown
constexpr int64_t kOfflineUpdatesPerStep = 8;

double Epsilon(const AgentConfig& c, int64_t env_steps) {
  const double progress = std::min(1.0, static_cast<double>(env_steps) / c.epsilon_steps);
  return c.epsilon_start + (c.epsilon_end - c.epsilon_start) * progress;
}

// The process's peak resident memory so far.
double PeakResidentMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // kilobytes on Linux
}

// Adds the seconds since construction to a counter when it goes out of scope.
class AddTime {
 public:
  explicit AddTime(double* total) : total_(total), start_(Clock::now()) {}
  ~AddTime() { *total_ += std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  double* total_;
  Clock::time_point start_;
};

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

const char* RelabelName(RelabelKind kind) {
  return kind == RelabelKind::kNone ? "none" : kind == RelabelKind::kOracle ? "oracle" : "higher";
}

}  // namespace

// One helper thread that runs a job while the caller does other work; Wait() rethrows what the
// job threw. It runs with one compute thread, as the caller does.
class Helper {
 public:
  Helper()
      : thread_([this] {
          pthread_setname_np(pthread_self(), "higher-actor");  // told apart in top -H and perf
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

namespace {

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

}  // namespace

nlohmann::json PartTimes::ToJson() const {
  return {{"collect", collect},
          {"learn", learn},
          {"meet", meet},
          {"evaluate", evaluate},
          {"checkpoint", checkpoint},
          {"rounds", rounds},
          {"collect_parts",
           {{"generator_training", generator_training},
            {"describing", describing},
            {"acting", acting},
            {"stepping", stepping},
            {"waiting_for_envs", waiting_for_envs},
            {"stepping_by_learner", stepping_by_learner}}},
          {"learn_parts", {{"sampling", sampling}, {"updating", updating}, {"sampling_by_actor", sampling_by_actor}}}};
}

TrainingRun::TrainingRun(const TrainOptions& options)
    : options_(options),
      c_(options.agent),
      ranks_(options.ranks),
      rank_(RankOf(options)),
      world_(options.ranks != nullptr ? options.ranks->size() : 1),
      stream_seed_(options.seed + static_cast<uint64_t>(rank_) * 0xD1B54A32D192ED03ULL),
      start_time_(Clock::now()),
      checkpoint_path_(options.out + "/checkpoint.bin"),
      metrics_path_(options.out + "/metrics.jsonl"),
      directory_ready_(PrepareRunDirectory(options)),
      lock_(rank_ == 0 ? std::make_unique<DirectoryLock>(options.out) : nullptr),
      sections_(JoinRun(options, checkpoint_path_)),
      models_(MakeWorldModels(options.env)),
      tokenizer_(RunTokenizer(options, sections_, checkpoint_path_)),
      token_length_(tokenizer_.max_length()),
      envs_(models_, c_.num_envs, GoalSplit::kTrain, c_.env_threads),
      obs_size_(envs_.observation_size()),
      num_envs_(c_.num_envs),
      learner_(c_, obs_size_, envs_.num_actions(), tokenizer_.vocab_size(), token_length_, options.seed,
               ColourTokenIds(tokenizer_)),
      helper_(c_.actor_thread ? std::make_unique<Helper>() : nullptr),
      actor_copy_(c_.actor_thread ? std::make_unique<Learner>(c_, obs_size_, envs_.num_actions(), tokenizer_.vocab_size(),
                                                              token_length_, options.seed, ColourTokenIds(tokenizer_))
                                  : nullptr),
      actor_(actor_copy_ ? actor_copy_.get() : &learner_),
      replay_((c_.replay_capacity + world_ - 1) / world_, obs_size_, token_length_),  // this rank's shard
      table_(tokenizer_, PhrasingSplit::kTrain),
      oracle_relabel_(options.env, table_, c_.balance_relabel_kinds),
      relabel_name_(RelabelName(options.relabel)),
      sample_(SampleOptionsFor(c_)),
      run_config_(RunConfig(options)),
      learner_rng_(stream_seed_ * 0x9E3779B97F4A7C15ULL + 17),
      actor_rng_(stream_seed_ * 0x9E3779B97F4A7C15ULL + 29),
      observations_(static_cast<size_t>(num_envs_) * obs_size_),
      next_observations_(observations_.size()),
      states_(num_envs_),
      rewards_(num_envs_),
      actions_(num_envs_),
      tokens_(static_cast<size_t>(num_envs_) * token_length_),
      lengths_(num_envs_),
      episode_seeds_(num_envs_),
      chosen_(num_envs_),
      observation_sizes_(num_envs_, obs_size_),
      results_(num_envs_),
      judge_(options.env),
      issued_readings_(tokenizer_) {
  if (options.relabel == RelabelKind::kOracle) source_ = &oracle_relabel_;
  if (options.relabel == RelabelKind::kHigher) {
    if (!options.make_learned_source) throw std::logic_error("--relabel higher: no learned relabel source was given");
    learned_source_ = options.make_learned_source(tokenizer_, replay_, stream_seed_);
    source_ = learned_source_.get();
  }
  if (c_.relabel_error > 0 && source_ != nullptr) {
    mislabelling_ = std::make_unique<Mislabelling>(options.env, table_, source_, c_.relabel_error,
                                                   LabelErrorKindFromName(c_.relabel_error_kind));
    source_ = mislabelling_.get();
  }
  if (ranks_ != nullptr) learner_.SumGradientsWith([ranks = ranks_](float* values, int64_t count) { ranks->Sum(values, count); }, world_);
}

TrainingRun::~TrainingRun() = default;

nlohmann::json TrainingRun::Run() {
  // Where the run starts: its checkpoint, or the datasets and nothing else.
  if (options_.resume) {
    Restore();
  } else {
    Begin();
  }
  RecordCommand();
  if (options_.offline) CheckOfflineData();
  if (!options_.offline) {
    if (in_flight_.is_array()) {
      RestoreEpisodes();
    } else {
      BeginEpisodes();
    }
  }

  // The loop: rounds of collecting and learning, an evaluation every eval_every env steps and at
  // the end; a stop (Ctrl-C) checkpoints at once.
  if (evaluation_due_ && !Evaluate()) return Interrupted();
  int64_t next_eval = (env_steps_ / c_.eval_every + 1) * c_.eval_every;
  while (env_steps_ < options_.steps) {
    Step();
    if (env_steps_ >= next_eval || env_steps_ >= options_.steps) {
      if (!Evaluate()) return Interrupted();
      next_eval += c_.eval_every;
    }
    if (options_.on_step) options_.on_step(env_steps_, RecentSuccess());
    if (StopRequested()) return Interrupted();
  }
  return last_;
}

void TrainingRun::Begin() {
  // The networks: fresh, or a trained agent's (--from).
  if (!options_.from.empty() && rank_ == 0) StartFrom(options_.from);
  // In a group, every rank's networks start as rank 0's (the same seed draws the same weights
  // only when no other thread draws from torch's generator meanwhile).
  if (ranks_ != nullptr && rank_ == 0) {
    for (int r = 1; r < world_; ++r) ranks_->Send(learner_.Serialize(), r);
  } else if (ranks_ != nullptr) {
    learner_.Deserialize(ranks_->Receive(0));
    if (actor_ != &learner_) actor_->CopyOnlineFrom(learner_);
  }
  LoadDatasets();
  if (source_ != nullptr) source_->Publish();
  if (rank_ > 0) return;
  WriteFileAtomically(options_.out + "/config.json", RunConfigFile(options_).dump(2) + "\n");
  tokenizer_.Save(options_.out + "/tokenizer.model");
}

void TrainingRun::StartFrom(const std::string& path) {
  const TrainedAgent trained = LoadTrainedAgent(path);
  if (BlockCounts(trained.env) != BlockCounts(options_.env)) {
    throw std::runtime_error("--from " + path + ": the agent acts on " + BlockCountsText(BlockCounts(trained.env)) +
                             " blocks, this run's world has " + BlockCountsText(BlockCounts(options_.env)));
  }
  if (trained.tokenizer->bytes() != tokenizer_.bytes()) {
    throw std::runtime_error("--from " + path + ": its tokenizer differs from this run's (train both with the same tokenizer section)");
  }
  try {
    learner_.Deserialize(trained.learner->Serialize());
  } catch (const std::runtime_error& e) {
    throw std::runtime_error("--from " + path + ": " + e.what() + " (start with the agent section it was trained with)");
  }
  if (actor_ != &learner_) actor_->CopyOnlineFrom(learner_);
}

void TrainingRun::LoadDatasets() {
  // Episode records go into the replay buffer before the first step. Pair records are not
  // the agent's (train-generator learns from them): a file of pairs alone is refused, and
  // pairs beside episodes are said to be skipped.
  const std::vector<int> counts = BlockCounts(options_.env);
  for (const std::string& path : options_.datasets) {
    RecordReader reader(path, false);
    Record record;
    std::vector<int32_t> tokens(token_length_);
    int64_t episodes = 0, pairs = 0;
    while (reader.Next(&record)) {
      if (record.kind != Record::Kind::kEpisode) ++pairs;
      if (record.kind != Record::Kind::kEpisode || record.episode.steps() == 0) continue;
      if (episodes++ % world_ != rank_) continue;  // each rank its share
      const EpisodeRecord& e = record.episode;
      if (std::find(counts.begin(), counts.end(), e.num_blocks) == counts.end()) {
        throw std::runtime_error(path + ":" + std::to_string(reader.line()) + ": episode has " +
                                 std::to_string(e.num_blocks) + " blocks, the config " + BlockCountsText(counts) +
                                 " (env.num_blocks)");
      }
      if (e.instruction.empty() && source_ == nullptr) {
        throw std::runtime_error(path + ":" + std::to_string(reader.line()) +
                                 ": an unlabelled episode (no instruction), and --relabel none learns from the episodes' "
                                 "own instructions: label the file first (higher data label) or train with --relabel "
                                 "oracle or higher");
      }
      const int count = tokenizer_.EncodePadded(e.instruction, tokens.data());
      std::vector<float> rewards(e.steps(), 0.0f);
      if (e.success) rewards.back() = 1.0f;
      DescribeStored(replay_.Add(e.states.data(), e.steps(), e.actions.data(), rewards.data(), e.success,
                                 tokens.data(), count, ObservationSize(e.num_blocks)));
    }
    if (episodes == 0 && pairs > 0) {
      throw std::runtime_error("--dataset " + path + ": " + std::to_string(pairs) +
                               " pair records and no episodes; pairs train the generator (higher train-generator "
                               "--data), the agent learns from episode records");
    }
    if (pairs > 0 && options_.on_message) {
      options_.on_message("--dataset " + path + ": " + std::to_string(pairs) + " pair records skipped (the agent reads the " +
                          std::to_string(episodes) + " episodes)");
    }
  }
}

// Offline, the datasets are all there is: a run that could not learn from them is refused
// before its first update, saying what to change.
void TrainingRun::CheckOfflineData() {
  int64_t successes = 0, episodes = 0;
  for (int64_t id = 0; id < replay_.episodes_stored(); ++id) {
    if (!replay_.Valid(id)) continue;
    ++episodes;
    successes += replay_.Episode(id).terminated ? 1 : 0;
  }
  if (episodes == 0) throw std::runtime_error("--offline needs --dataset with at least one episode");
  const int64_t transitions = replay_.transitions();
  if (transitions < c_.batch_size) {
    throw std::runtime_error("--offline: the datasets hold " + std::to_string(transitions) +
                             " transitions" + (world_ > 1 ? " on this rank" : "") + ", fewer than agent.batch_size " +
                             std::to_string(c_.batch_size) + ": give more episodes or lower agent.batch_size");
  }
  if (successes > 0) return;
  if (source_ == nullptr) {
    throw std::runtime_error("--offline --relabel none: none of the " + std::to_string(episodes) +
                             " episodes in the datasets reached its instruction, so every reward is 0 and there is "
                             "nothing to learn: relabel in hindsight (--relabel oracle or higher), or give episodes "
                             "that succeed");
  }
  if (options_.on_message) {
    options_.on_message("no episode of the " + std::to_string(episodes) +
                        " in the datasets reached its instruction: the agent learns from hindsight labels alone");
  }
}

nlohmann::json TrainingRun::EpisodesInFlight() {
  nlohmann::json episodes = nlohmann::json::array();
  if (options_.offline) return episodes;
  for (int i = 0; i < num_envs_; ++i) {
    const int32_t* tokens = tokens_.data() + static_cast<size_t>(i) * token_length_;
    episodes.push_back({{"seed", episode_seeds_[i]},
                        {"goal", GoalIndex(envs_.env(i).goal())},
                        {"tokens", std::vector<int32_t>(tokens, tokens + lengths_[i])},
                        {"actions", actions_[i]},
                        {"rewards", rewards_[i]}});
  }
  return episodes;
}

void TrainingRun::RestoreEpisodes() {
  if (static_cast<int>(in_flight_.size()) != num_envs_) {
    throw std::runtime_error(checkpoint_path_ + ": " + std::to_string(in_flight_.size()) +
                             " episodes under way, the config has agent.num_envs " + std::to_string(num_envs_));
  }
  for (int i = 0; i < num_envs_; ++i) {
    // The scene, the task and the instruction as they were.
    const nlohmann::json& episode = in_flight_[i];
    float* observation = observations_.data() + static_cast<size_t>(i) * obs_size_;
    episode_seeds_[i] = episode.at("seed").get<uint64_t>();
    BlockWorld& world = envs_.Reset(i, episode_seeds_[i], observation);
    const int size = world.observation_size();
    world.SetGoal(GoalFromIndex(episode.at("goal").get<int>()));
    const std::vector<int32_t> tokens = episode.at("tokens").get<std::vector<int32_t>>();
    if (tokens.size() > static_cast<size_t>(token_length_)) throw std::runtime_error(checkpoint_path_ + ": instruction too long");
    std::fill_n(tokens_.begin() + static_cast<size_t>(i) * token_length_, token_length_, 0);
    std::copy(tokens.begin(), tokens.end(), tokens_.begin() + static_cast<size_t>(i) * token_length_);
    lengths_[i] = static_cast<int32_t>(tokens.size());

    // Its pushes so far, replayed: the same states, and the same rewards (checked).
    states_[i].assign(observation, observation + size);
    actions_[i] = episode.at("actions").get<std::vector<int>>();
    rewards_[i] = episode.at("rewards").get<std::vector<float>>();
    for (size_t t = 0; t < actions_[i].size(); ++t) {
      StepResult result;
      world.Step(actions_[i][t], observation, &result);
      if (t >= rewards_[i].size() || result.reward != rewards_[i][t] || result.terminated || result.truncated) {
        throw std::runtime_error(checkpoint_path_ + ": env " + std::to_string(i) +
                                 "'s episode does not replay as it was recorded (another build or machine?)");
      }
      states_[i].insert(states_[i].end(), observation, observation + size);
    }
  }
  in_flight_ = nlohmann::json();
}

void TrainingRun::BeginEpisodes() {
  for (int i = 0; i < num_envs_; ++i) BeginEpisode(i);
}

void TrainingRun::BeginEpisode(int i) {
  // New scene and task (or a given instruction) from a seed derived from the episode count.
  std::string text;
  BlockWorld* world = nullptr;
  for (int attempt = 0;; ++attempt) {
    episode_seeds_[i] = stream_seed_ * 1000003ULL + static_cast<uint64_t>(episodes_++) * 7919ULL + attempt;
    world = &envs_.Reset(i, episode_seeds_[i], observations_.data() + i * obs_size_);
    if (options_.instructions.empty()) {
      text = RealizeRandom(world->goal(), PhrasingSplit::kTrain, actor_rng_);
      break;
    }
    if (PickGivenGoal(options_.instructions, world, actor_rng_, &text)) break;
    if (attempt > 1000) throw std::runtime_error("no scene leaves any of the given instructions open");
  }
  lengths_[i] = tokenizer_.EncodePadded(text, tokens_.data() + i * token_length_);
  states_[i].assign(observations_.begin() + i * obs_size_, observations_.begin() + i * obs_size_ + world->observation_size());
  actions_[i].clear();
  rewards_[i].clear();
}

// (On the actor's thread: it reads the buffer while the learner samples it; neither writes.)
void TrainingRun::DescribeStored(int64_t id) {
  if (source_ == nullptr || !replay_.Valid(id)) return;
  source_->OnEpisodeStored(replay_.Episode(id));
  issued_.clear();
  source_->TakeIssued(&issued_);
  // The oracle's verdict: achieved at the described state, not at the state described from.
  for (const IssuedLabel& label : issued_) {
    if (!replay_.Valid(label.episode)) continue;
    const EpisodeView episode = replay_.Episode(label.episode);
    const Reading& said = issued_readings_.Read(label.tokens.data(), static_cast<int>(label.tokens.size()));
    const DescriptionVerdict verdict =
        JudgeDescription(judge_, said.text, said.parsed, episode.state(label.from_state), episode.state(label.state),
                         BlockCountOf(episode.observation_size));
    judged_[verdict.kind] += 1;
    correct_[verdict.kind] += verdict.achieved;
  }
}

void TrainingRun::Step() {
  // Offline, the run counts updates (a few a step: the loop checks for a stop between them).
  if (options_.offline) {
    const int64_t updates = std::min<int64_t>(kOfflineUpdatesPerStep, options_.steps - env_steps_);
    Learn(static_cast<double>(updates));
    env_steps_ += updates;
    return;
  }
  {
    AddTime timed(&times_.rounds);
    // The batches the actor may sample ahead: known once learning has started, and only worth
    // drawing on the actor's own thread (one thread samples each as the update needs it).
    const double added = static_cast<double>(num_envs_) * c_.updates_per_step;
    round_batches_ = helper_ != nullptr && learning_ready_ ? static_cast<int>(owed_updates_ + added) : 0;
    batches_sampled_ = 0;
    if (static_cast<int>(batches_.size()) < round_batches_) batches_.resize(round_batches_);
    const double learner_before = times_.learn + times_.stepping_by_learner, actor_before = times_.collect;
    RunBoth(
        helper_.get(),
        [&] {
          Learn(added);
          StepClaimedEnvs(&times_.stepping_by_learner);
        },
        [&] { Collect(); });
    sample_first_ = times_.learn + times_.stepping_by_learner - learner_before > times_.collect - actor_before;
  }
  Meet();
  env_steps_ += static_cast<int64_t>(num_envs_) * world_;  // every rank steps as many
}

void TrainingRun::Collect() {
  AddTime timed(&times_.collect);
  // Act first: from then on the learner may step envs once its updates are done.
  next_env_.store(0);
  envs_stepped_.store(0);
  ChooseActions();
  if (c_.env_threads == 0) actions_chosen_.store(true, std::memory_order_release);
  if (sample_first_) SampleAhead();  // the learner is the one the rounds wait for

  // The source's own work, and the labels of what the last meeting stored.
  if (source_ != nullptr) {
    AddTime timed(&times_.generator_training);
    source_->Work();
  }
  {
    AddTime timed(&times_.describing);
    for (const int64_t id : stored_ids_) DescribeStored(id);
    stored_ids_.clear();
  }

  // Step the envs the learner has not claimed (or all, on the VecEnv's own threads), then record.
  if (c_.env_threads > 0) {
    AddTime timed(&times_.stepping);
    envs_.Step(chosen_.data(), next_observations_.data(), results_.data());
  } else {
    StepClaimedEnvs(&times_.stepping);
    SampleAhead();
    AddTime timed(&times_.waiting_for_envs);
    while (envs_stepped_.load(std::memory_order_acquire) < num_envs_) std::this_thread::yield();
    actions_chosen_.store(false);  // no more claims until the next Collect has chosen
  }
  RecordSteps();
}

void TrainingRun::ChooseActions() {
  // Greedy on the actor's network, or at random.
  const double epsilon = Epsilon(c_, env_steps_);
  std::uniform_real_distribution<double> unit(0, 1);
  for (int i = 0; i < num_envs_; ++i) observation_sizes_[i] = envs_.observation_size(i);
  {
    AddTime timed(&times_.acting);
    GreedyActionsByRow(*actor_, observations_.data(), obs_size_, observation_sizes_.data(), tokens_.data(),
                       lengths_.data(), num_envs_, token_length_, chosen_.data());
  }
  for (int i = 0; i < num_envs_; ++i) {
    // A random push of one of the env's own blocks.
    if (unit(actor_rng_) < epsilon) {
      chosen_[i] = std::uniform_int_distribution<int>(0, envs_.env(i).num_actions() - 1)(actor_rng_);
    }
  }
}

void TrainingRun::StepClaimedEnvs(double* seconds) {
  if (!actions_chosen_.load(std::memory_order_acquire)) return;  // the actor steps them all
  AddTime timed(seconds);
  for (int i = next_env_.fetch_add(1); i < num_envs_; i = next_env_.fetch_add(1)) {
    try {
      envs_.env(i).Step(chosen_[i], next_observations_.data() + i * obs_size_, &results_[i]);
    } catch (...) {
      envs_stepped_.fetch_add(1, std::memory_order_release);  // the actor must not wait for it
      throw;
    }
    envs_stepped_.fetch_add(1, std::memory_order_release);
  }
}

void TrainingRun::RecordSteps() {
  // Record each env's step, and stage the finished episodes for the meeting.
  for (int i = 0; i < num_envs_; ++i) {
    const float* next = next_observations_.data() + i * obs_size_;
    states_[i].insert(states_[i].end(), next, next + observation_sizes_[i]);
    actions_[i].push_back(chosen_[i]);
    rewards_[i].push_back(results_[i].reward);
    std::copy(next, next + obs_size_, observations_.data() + i * obs_size_);
    if (!results_[i].terminated && !results_[i].truncated) continue;
    finished_.push_back({std::move(states_[i]), std::move(rewards_[i]), std::move(actions_[i]),
                         std::vector<int32_t>(tokens_.begin() + i * token_length_,
                                              tokens_.begin() + i * token_length_ + lengths_[i]),
                         results_[i].terminated, observation_sizes_[i]});
    recent_.push_back(results_[i].terminated ? 1 : 0);
    if (recent_.size() > kRecentEpisodes) recent_.pop_front();
    BeginEpisode(i);
  }
}

void TrainingRun::Learn(double updates) {
  AddTime timed(&times_.learn);
  owed_updates_ += updates;
  if (!ReadyToLearn()) return;
  for (int j = 0; owed_updates_ >= 1; ++j) {
    owed_updates_ -= 1;
    const Batch& batch = NextBatch(j);
    UpdateStats stats;
    {
      AddTime timed(&times_.updating);
      stats = learner_.Update(batch);
    }
    // A non-finite update is skipped; too many in a row stop the run.
    if (!stats.finite) {
      ++nonfinite_;
      if (++nonfinite_in_a_row_ >= c_.max_nonfinite_in_a_row) {
        throw std::runtime_error(std::to_string(nonfinite_in_a_row_) + " updates in a row had a non-finite loss or Q (at " +
                                 std::to_string(env_steps_) + " " + Unit() + "; agent.max_nonfinite_in_a_row is " +
                                 std::to_string(c_.max_nonfinite_in_a_row) +
                                 "): lower agent.learning_rate or check the rewards; the last checkpoint is intact");
      }
      continue;
    }
    nonfinite_in_a_row_ = 0;
    loss_sum_ += stats.loss;
    q_sum_ += stats.mean_q;
    ++update_count_;
    relabelled_ += batch.relabelled;
    if (batch.relabelled > 0 && first_relabel_step_ < 0) first_relabel_step_ = env_steps_;
    sampled_ += batch.size;
  }
  std::lock_guard<std::mutex> lock(sample_mutex_);
  round_batches_ = batches_sampled_ = 0;  // a Learn called on its own starts afresh
}

const Batch& TrainingRun::NextBatch(int j) {
  std::lock_guard<std::mutex> lock(sample_mutex_);
  if (j < batches_sampled_) return batches_[j];  // the actor drew it
  if (j >= static_cast<int>(batches_.size())) batches_.resize(j + 1);  // beyond what the actor may touch
  AddTime timed(&times_.sampling);
  replay_.Sample(sample_, source_, learner_rng_, &batches_[j]);
  batches_sampled_ = j + 1;
  return batches_[j];
}

void TrainingRun::SampleAhead() {
  for (;;) {
    std::lock_guard<std::mutex> lock(sample_mutex_);
    if (batches_sampled_ >= round_batches_) return;
    AddTime timed(&times_.sampling_by_actor);
    replay_.Sample(sample_, source_, learner_rng_, &batches_[batches_sampled_]);
    ++batches_sampled_;
  }
}

// learning_starts and replay_capacity count transitions over all ranks, each rank holding its
// share. Agreed between ranks, so that all make the same updates (each sums gradients over them).
bool TrainingRun::ReadyToLearn() {
  if (learning_ready_ || options_.offline) return true;  // offline, the whole dataset is there from the start
  double not_ready = replay_.transitions() < (c_.learning_starts + world_ - 1) / world_ ? 1 : 0;
  if (ranks_ != nullptr) ranks_->Sum(&not_ready, 1);
  learning_ready_ = not_ready == 0;
  return learning_ready_;
}

// Agreed too: every rank stops at the same step, so that one checkpoint holds them all.
bool TrainingRun::StopRequested() {
  double stop = options_.stop != nullptr && options_.stop->load() ? 1 : 0;
  if (ranks_ != nullptr) ranks_->Sum(&stop, 1);
  return stop > 0;
}

void TrainingRun::Meet() {
  AddTime timed(&times_.meet);
  for (const Finished& e : finished_) {
    stored_ids_.push_back(replay_.Add(e.states.data(), static_cast<int>(e.actions.size()), e.actions.data(),
                                      e.rewards.data(), e.terminated, e.tokens.data(), static_cast<int>(e.tokens.size()),
                                      e.observation_size));
  }
  finished_.clear();
  if (source_ != nullptr) source_->Publish();
  if (actor_ != &learner_) actor_->CopyOnlineFrom(learner_);
}

bool TrainingRun::Evaluate() {
  // Half of each split is played on the actor's copy of the network: it must be the learner's
  // (online, every meeting refreshes it; offline nothing else does).
  if (actor_ != &learner_) actor_->CopyOnlineFrom(learner_);
  Evaluation evaluation;
  {
    AddTime timed(&times_.evaluate);
    evaluation = EvaluateSplits();
  }
  // Stopped part-way (Ctrl-C): no line, and the checkpoint says the evaluation is owed.
  if (evaluation.interrupted()) {
    evaluation_due_ = true;
    return false;
  }
  const double wall = WallSeconds();
  nlohmann::json line = MetricsLine(evaluation, wall);
  if (learned_source_ != nullptr) line.update(GeneratorTelemetry());
  if (mislabelling_ != nullptr) {
    line["relabel_errors"] = mislabelling_->errors();
    line["relabel_error_share"] = mislabelling_->error_share();
  }
  loss_sum_ = q_sum_ = 0;
  update_count_ = relabelled_ = sampled_ = 0;
  evaluation_due_ = false;
  if (rank_ == 0) AppendMetricsLine(line);
  {
    AddTime timed(&times_.checkpoint);
    Checkpoint(wall);
  }
  last_ = line;
  if (options_.on_eval && rank_ == 0) options_.on_eval(line);
  return true;
}

// Each split in two halves of this rank's share of its episodes: the second on the helper with
// the actor's copy of the network (the same weights by now).
EvalResult TrainingRun::EvaluateSplit(GoalSplit goals, PhrasingSplit phrasings) {
  const int begin = c_.eval_episodes * rank_ / world_, end = c_.eval_episodes * (rank_ + 1) / world_;
  EvalSpec first, second;
  first.goals = second.goals = goals;
  first.phrasings = second.phrasings = phrasings;
  first.stop = second.stop = options_.stop;
  first.episodes = (end - begin) / 2;
  second.episodes = end - begin - first.episodes;
  first.seed_base = kEvalSeedBase + begin;
  second.seed_base = first.seed_base + first.episodes;
  EvalResult result, other;
  RunBoth(
      helper_.get(), [&] { if (first.episodes > 0) result = higher::Evaluate(learner_, models_, tokenizer_, first); },
      [&] { if (second.episodes > 0) other = higher::Evaluate(*actor_, models_, tokenizer_, second); });
  result.Add(other);
  return result;
}

namespace {

// An evaluation's counts as numbers, to be summed over ranks, and back (from *at, advancing it).
void AppendCounts(const EvalResult& r, std::vector<double>* counts) {
  counts->insert(counts->end(), {static_cast<double>(r.episodes), static_cast<double>(r.successes),
                                 static_cast<double>(r.steps_of_successes), r.interrupted ? 1.0 : 0.0});
  for (const auto* array : {&r.episodes_by_kind, &r.successes_by_kind}) counts->insert(counts->end(), array->begin(), array->end());
  for (const auto* array : {&r.episodes_by_relation, &r.successes_by_relation}) {
    counts->insert(counts->end(), array->begin(), array->end());
  }
  for (const auto* array : {&r.episodes_by_blocks, &r.successes_by_blocks}) counts->insert(counts->end(), array->begin(), array->end());
}

EvalResult CountsAt(const double** at) {
  const double* p = *at;
  EvalResult r;
  r.episodes = static_cast<int>(*p++);
  r.successes = static_cast<int>(*p++);
  r.steps_of_successes = static_cast<int64_t>(*p++);
  r.interrupted = *p++ > 0;
  for (auto* array : {&r.episodes_by_kind, &r.successes_by_kind}) {
    for (int& count : *array) count = static_cast<int>(*p++);
  }
  for (auto* array : {&r.episodes_by_relation, &r.successes_by_relation}) {
    for (int& count : *array) count = static_cast<int>(*p++);
  }
  for (auto* array : {&r.episodes_by_blocks, &r.successes_by_blocks}) {
    for (int& count : *array) count = static_cast<int>(*p++);
  }
  *at = p;
  return r;
}

}  // namespace

TrainingRun::Evaluation TrainingRun::EvaluateSplits() {
  Evaluation evaluation;
  evaluation.train = EvaluateSplit(GoalSplit::kTrain, PhrasingSplit::kTrain);
  evaluation.heldout = EvaluateSplit(GoalSplit::kHeldout, PhrasingSplit::kTrain);
  evaluation.phrasings = EvaluateSplit(GoalSplit::kTrain, PhrasingSplit::kHeldout);
  evaluation.episodes = episodes_;
  evaluation.transitions = replay_.transitions();
  if (ranks_ == nullptr) return evaluation;

  // In a group: the counts of every rank's share, summed (exact: counts below 2^53).
  std::vector<double> counts = {static_cast<double>(episodes_), static_cast<double>(replay_.transitions())};
  for (const EvalResult* split : {&evaluation.train, &evaluation.heldout, &evaluation.phrasings}) AppendCounts(*split, &counts);
  ranks_->Sum(counts.data(), static_cast<int64_t>(counts.size()));
  const double* at = counts.data() + 2;
  evaluation.episodes = static_cast<int64_t>(counts[0]);
  evaluation.transitions = static_cast<int64_t>(counts[1]);
  for (EvalResult* split : {&evaluation.train, &evaluation.heldout, &evaluation.phrasings}) *split = CountsAt(&at);
  return evaluation;
}

nlohmann::json TrainingRun::MetricsLine(const Evaluation& evaluation, double wall) const {
  const nlohmann::json train_json = evaluation.train.ToJson(), heldout_json = evaluation.heldout.ToJson(),
                       phrasings_json = evaluation.phrasings.ToJson();
  nlohmann::json line = {
      {"env_steps", options_.offline ? 0 : env_steps_},  // offline, the run steps no env
      {"updates", learner_.updates()},
      {"episodes", evaluation.episodes},
      {"wall_s", wall},
      {"success_train", evaluation.train.success()},
      {"success_train_by_kind", train_json["by_kind"]},
      {"success_heldout", evaluation.heldout.success()},
      {"success_heldout_by_kind", heldout_json["by_kind"]},
      {"success_heldout_by_relation", heldout_json["by_relation"]},
      {"success_heldout_phrasings", evaluation.phrasings.success()},
      {"success_heldout_phrasings_by_kind", phrasings_json["by_kind"]},
      // The episodes behind each rate, for its interval (success_S... has episodes_S...).
      {"episodes_train", evaluation.train.episodes},
      {"episodes_train_by_kind", train_json["episodes_by_kind"]},
      {"episodes_heldout", evaluation.heldout.episodes},
      {"episodes_heldout_by_kind", heldout_json["episodes_by_kind"]},
      {"episodes_heldout_by_relation", heldout_json["episodes_by_relation"]},
      {"episodes_heldout_phrasings", evaluation.phrasings.episodes},
      {"episodes_heldout_phrasings_by_kind", phrasings_json["episodes_by_kind"]},
      {"training_success_recent", RecentSuccess()},
      {"loss", update_count_ > 0 ? loss_sum_ / update_count_ : 0.0},
      {"mean_q", update_count_ > 0 ? q_sum_ / update_count_ : 0.0},
      {"epsilon", Epsilon(c_, env_steps_)},
      {"relabel", relabel_name_},
      {"relabel_share", sampled_ > 0 ? static_cast<double>(relabelled_) / sampled_ : 0.0},
      {"first_relabel_env_steps", first_relabel_step_},
      {"nonfinite_updates", nonfinite_},
      {"replay_transitions", evaluation.transitions},
      {"time_s", TimesJson()},
      {"peak_rss_mb", PeakResidentMegabytes()},
  };
  // A mixed world: success per block count too (keys "2" ... "5").
  if (MixedBlocks(options_.env)) {
    for (const char* split : {"train", "heldout"}) {
      const nlohmann::json& json = std::string(split) == "train" ? train_json : heldout_json;
      line[std::string("success_") + split + "_by_blocks"] = json.value("by_blocks", nlohmann::json::object());
      line[std::string("episodes_") + split + "_by_blocks"] = json.value("episodes_by_blocks", nlohmann::json::object());
    }
  }
  return line;
}

// Where the time went; in a group, also the seconds in collectives (communication, and waiting
// for the slowest rank), which overlap the parts they are made in.
nlohmann::json TrainingRun::TimesJson() const {
  nlohmann::json times = times_.ToJson();
  if (ranks_ != nullptr) times["collectives"] = ranks_->seconds();
  return times;
}

nlohmann::json TrainingRun::GeneratorTelemetry() {
  // The source's own figures, and the oracle's judgement of what it issued since the last line.
  nlohmann::json telemetry = learned_source_->Stats();
  int64_t all_judged = 0, all_correct = 0;
  nlohmann::json precision_by_kind = nlohmann::json::object(), labels_by_kind = nlohmann::json::object();
  for (int k = 0; k < kNumVerdictKinds; ++k) {
    all_judged += judged_[k];
    all_correct += correct_[k];
    if (judged_[k] == 0) continue;
    precision_by_kind[VerdictKindName(k)] = static_cast<double>(correct_[k]) / judged_[k];
    labels_by_kind[VerdictKindName(k)] = judged_[k];
  }
  telemetry["generator_labels"] = all_judged;
  telemetry["generator_precision"] = all_judged > 0 ? static_cast<double>(all_correct) / all_judged : 0.0;
  telemetry["generator_precision_by_kind"] = precision_by_kind;
  telemetry["generator_labels_by_kind"] = labels_by_kind;
  judged_.fill(0);
  correct_.fill(0);
  return telemetry;
}

void TrainingRun::AppendMetricsLine(const nlohmann::json& line) {
  metric_lines_.push_back(line.dump());
  std::string metrics;
  for (const std::string& l : metric_lines_) metrics += l + "\n";
  WriteFileAtomically(metrics_path_, metrics);
}

nlohmann::json TrainingRun::Interrupted() {
  Checkpoint(WallSeconds());
  return nlohmann::json{
      {"interrupted", true}, {"env_steps", options_.offline ? 0 : env_steps_}, {"updates", learner_.updates()}};
}

double TrainingRun::WallSeconds() const {
  return wall_before_ + std::chrono::duration<double>(Clock::now() - start_time_).count();
}

double TrainingRun::RecentSuccess() const {
  double sum = 0;
  for (int success : recent_) sum += success;
  return recent_.empty() ? 0.0 : sum / recent_.size();
}

}  // namespace higher
