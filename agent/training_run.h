// One training run in phases. The constructor opens the run directory (lock, checks) and builds
// the world, the tokenizer, the learner and the relabel source; then Restore (from the
// checkpoint) or Begin (datasets, config.json), then rounds of Step (Collect beside Learn, then
// Meet) with Evaluate and Checkpoint on schedule. Run() is that loop; Train() (train.h) calls it,
// and tests run the phases one at a time. The phases are in training_run.cc; the run directory
// (restore, resume checks, the checkpoint) in run_directory.cc, the ranks' agreement at the start
// in rank_agreement.cc.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "agent/batch.h"
#include "agent/evaluate.h"
#include "agent/learner.h"
#include "agent/mislabelling.h"
#include "agent/readings.h"
#include "agent/relabel.h"
#include "agent/replay.h"
#include "agent/train.h"
#include "base/file_util.h"
#include "envs/oracle.h"
#include "envs/vec_env.h"
#include "tokenizer/tokenizer.h"

namespace higher {

class Helper;  // the actor's thread (training_run.cc)

// Seconds spent in each part of the loop by this process (the parts overlap with an actor
// thread): where the time goes, for docs/performance.md. `rounds` is the wall time of the
// rounds (Collect beside Learn), so rounds - learn - stepping_by_learner is what the learner
// waited for the actor and rounds - collect what the actor waited for the learner. Collect and Learn are split in their
// stages: the generator's training slices, describing stored episodes, acting and stepping the
// envs; sampling batches and updating. Each thread does some of the other's work when it has
// time: the envs the learner stepped count as stepping_by_learner, the batches the actor
// sampled ahead as sampling_by_actor.
struct PartTimes {
  double collect = 0, learn = 0, meet = 0, evaluate = 0, checkpoint = 0, rounds = 0;
  double generator_training = 0, describing = 0, acting = 0, stepping = 0;  // inside collect
  double waiting_for_envs = 0;  // inside collect: for the envs the learner is stepping
  double stepping_by_learner = 0;  // the envs the learner stepped, after its updates (not in learn)
  double sampling = 0, updating = 0;                                         // inside learn
  double sampling_by_actor = 0;  // the learner's batches the actor sampled ahead (inside collect)
  nlohmann::json ToJson() const;
};

class TrainingRun {
 public:
  // Refuses a run directory that is locked, missing on --resume, or already holding a run
  // without it (std::runtime_error, one line).
  explicit TrainingRun(const TrainOptions& options);
  ~TrainingRun();
  TrainingRun(const TrainingRun&) = delete;
  TrainingRun& operator=(const TrainingRun&) = delete;

  // The whole run: Restore or Begin, then Step until options.steps, evaluating every
  // agent.eval_every env steps and at the end. Returns the last metrics line, or
  // {"interrupted": true, "env_steps": N} after a stop.
  nlohmann::json Run();

  // The phases, in the order Run() calls them.
  void Restore();  // counters, networks, buffer, random streams and source from the checkpoint
  // Restore's check: the relabel source and the config (this command's and config.json) are the
  // checkpoint's; throws naming the first key that differs.
  void CheckResumedConfig(const nlohmann::json& meta) const;
  // The episodes under way at the checkpoint, for it to save, and rebuilt on resume by resetting
  // each env to its scene and replaying its pushes (the physics is deterministic).
  nlohmann::json EpisodesInFlight();
  void RestoreEpisodes();
  void Begin();    // a fresh run: datasets into the buffer, config.json and tokenizer.model
  void RecordCommand() const;  // rank 0: this command, appended to commands.txt
  void BeginEpisodes();  // a new episode in every env
  // One round. The actor thread's rules: Collect runs on the helper thread while Learn runs on
  // this one. Collect reads the buffer and writes only the actor's state (its network copy,
  // actor_rng_, the envs, the episodes under way, finished_, recent_) and the source's pending
  // labels; Learn samples the buffer and writes the learner, learner_rng_ and the update
  // counters. Two hand-overs cross between them: an env the learner claims (StepClaimedEnvs,
  // after its updates) is stepped on its thread, and a batch the actor samples ahead
  // (SampleAhead, under sample_mutex_) is drawn on the actor's. Nothing else runs until Meet,
  // which alone writes the buffer and publishes labels.
  void Step();
  void Collect();               // act, describe what the last Meet stored, step the envs, record
  void Learn(double updates);   // owed updates, once the buffer has learning_starts transitions
  void Meet();                  // finished episodes into the buffer, labels published, network copied
  // Greedy evaluation of the three splits, its metrics line and a checkpoint; false when a stop
  // cut it short (the run then owes it: a resumed run evaluates first).
  bool Evaluate();
  void Checkpoint(double wall);
  nlohmann::json Interrupted();  // a checkpoint at once, from which --resume continues

  int64_t env_steps() const { return env_steps_; }
  double owed_updates() const { return owed_updates_; }
  int64_t updates() const { return learner_.updates(); }
  const Learner& learner() const { return learner_; }
  const ReplayBuffer& replay() const { return replay_; }
  int finished_episodes() const { return static_cast<int>(finished_.size()); }

 private:
  // An episode the actor finished since the last meeting, added to the buffer there.
  struct Finished {
    std::vector<float> states, rewards;
    std::vector<int> actions;
    std::vector<int32_t> tokens;
    bool terminated = false;
    int observation_size = 0;  // its scene's block count's
  };
  // The three splits' results of one evaluation.
  struct Evaluation {
    EvalResult train, heldout, phrasings;
    int64_t episodes = 0, transitions = 0;  // collected and stored so far, over all ranks
    bool interrupted() const { return train.interrupted || heldout.interrupted || phrasings.interrupted; }
  };

  void LoadDatasets();
  void CheckOfflineData();
  void StartFrom(const std::string& path);  // --from: a trained agent's networks and optimizer  // refuses datasets an offline run cannot learn from
  const char* Unit() const { return options_.offline ? "updates" : "env steps"; }  // what the run counts
  bool ReadyToLearn();   // the buffer holds learning_starts transitions (on every rank)
  // A round's env steps, shared by the two threads: once the actor has chosen the actions,
  // either thread claims the next env and steps it (the learner when its updates are done), so
  // the physics fills whichever thread has time. An env's step is the same on either thread.
  void ChooseActions();
  void StepClaimedEnvs(double* seconds);
  void RecordSteps();  // after every env stepped: the episodes' records, finished ones staged
  // A round's batches, in the order its updates use them: the learner samples each when it needs
  // it, unless the actor, done with its own work, sampled it ahead. Both sample under
  // sample_mutex_, in turn, from learner_rng_: the same batches whichever thread drew them.
  const Batch& NextBatch(int j);  // the learner's j-th batch of this Learn call
  void SampleAhead();             // the actor's share
  bool StopRequested();  // a stop (Ctrl-C) here or on any other rank
  void BeginEpisode(int i);
  void DescribeStored(int64_t id);  // the source labels a stored episode; the oracle judges the labels
  EvalResult EvaluateSplit(GoalSplit goals, PhrasingSplit phrasings);
  Evaluation EvaluateSplits();
  nlohmann::json MetricsLine(const Evaluation& evaluation, double wall) const;
  nlohmann::json GeneratorTelemetry();  // the oracle's verdicts on the labels since the last line
  void AppendMetricsLine(const nlohmann::json& line);
  nlohmann::json TimesJson() const;
  double WallSeconds() const;
  double RecentSuccess() const;

  // What the run is: options and the files it owns.
  const TrainOptions& options_;
  const AgentConfig& c_;
  // The data-parallel group (null: one process), this process's rank in it, and its seed for
  // the streams that differ between ranks (envs, actor, batches); rank 0's is options.seed.
  RankGroup* const ranks_;
  const int rank_, world_;
  const uint64_t stream_seed_;
  const std::chrono::steady_clock::time_point start_time_;
  const std::string checkpoint_path_, metrics_path_;
  const bool directory_ready_;           // made (or checked) before the lock is taken
  const std::unique_ptr<DirectoryLock> lock_;  // one process per run directory (rank 0's)
  std::map<std::string, std::string> sections_;  // the checkpoint's, on --resume, until restored

  // The world, the language and the networks.
  const WorldModels models_;  // one per block count of the world (one unless it is mixed)
  const Tokenizer tokenizer_;
  const int token_length_;
  VecEnv envs_;
  const int obs_size_, num_envs_;
  Learner learner_;
  std::unique_ptr<Helper> helper_;       // with an actor thread: the thread ...
  std::unique_ptr<Learner> actor_copy_;  // ... and its copy of the network
  Learner* const actor_;                 // the network the actor acts with
  ReplayBuffer replay_;
  const InstructionTable table_;
  OracleRelabel oracle_relabel_;
  std::unique_ptr<RelabelSource> learned_source_;
  std::unique_ptr<Mislabelling> mislabelling_;  // agent.relabel_error > 0: wraps the source
  RelabelSource* source_ = nullptr;      // none, the oracle or the learned source (or its wrapper)
  const char* relabel_name_;
  const SampleOptions sample_;
  const nlohmann::json run_config_;      // the sections config.json and every checkpoint carry

  // Counters and random streams, fresh or restored. The actor and the learner draw from streams
  // of their own, so that running them on two threads changes nothing.
  std::mt19937_64 learner_rng_, actor_rng_;
  int64_t env_steps_ = 0, episodes_ = 0, nonfinite_ = 0, nonfinite_in_a_row_ = 0;
  double owed_updates_ = 0, wall_before_ = 0;
  int64_t first_relabel_step_ = -1;  // env steps at the first batch with a relabelled row
  bool evaluation_due_ = false;      // a stop cut the evaluation at env_steps_ short
  bool learning_ready_ = false;      // ReadyToLearn has been true (the buffer only grows)
  std::vector<std::string> metric_lines_;
  nlohmann::json last_;              // the last metrics line

  // The episodes under way, one per env, and what the actor hands over at the next meeting.
  std::vector<float> observations_, next_observations_;
  std::vector<std::vector<float>> states_, rewards_;
  std::vector<std::vector<int>> actions_;
  std::vector<int32_t> tokens_, lengths_;
  std::vector<uint64_t> episode_seeds_;  // each episode's scene, so a resume can replay it
  nlohmann::json in_flight_;            // restored episodes under way, until RestoreEpisodes
  std::vector<int> chosen_;
  std::vector<int> observation_sizes_;  // per env, its scene's (the envs' rows hold the largest)
  std::vector<StepResult> results_;
  std::atomic<bool> actions_chosen_{false};          // this round's chosen_ are set
  std::atomic<int> next_env_{0}, envs_stepped_{0};  // this round's claims and finished steps
  std::vector<Finished> finished_;
  std::vector<int64_t> stored_ids_;  // episodes added at the last meeting, to be described
  std::deque<int> recent_;           // outcomes of the last collected episodes

  std::vector<Batch> batches_;
  std::mutex sample_mutex_;
  int round_batches_ = 0;    // the updates this round will make, when known before it (else 0)
  int batches_sampled_ = 0;  // of this round's, under sample_mutex_
  bool sample_first_ = false;  // the learner took longer last round: the actor samples before its own work

  // Metrics accumulated between evaluations.
  PartTimes times_;
  double loss_sum_ = 0, q_sum_ = 0;
  int64_t update_count_ = 0, relabelled_ = 0, sampled_ = 0;
  // The oracle judges each label a learned source issued (only measured, never fed back).
  const Oracle judge_;
  Readings issued_readings_;  // the issued labels' texts, read on the actor thread
  std::array<int64_t, kNumVerdictKinds> judged_{}, correct_{};  // by verdict kind of the text
  std::vector<IssuedLabel> issued_;
};

}  // namespace higher
