// HIGhER's relabel source: a learned generator describes what failed episodes achieved, and
// those descriptions replace their goals. It is built from a tokenizer and the replay buffer
// only: there is no oracle in its type, so this path cannot consult one. What it learns from
// is the agent's own reward signal (which episodes reached their instruction).
#pragma once

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "agent/readings.h"
#include "agent/relabel.h"
#include "agent/replay.h"
#include "instruction_gen/config.h"
#include "instruction_gen/models.h"
#include "tokenizer/tokenizer.h"

namespace higher {

class ByteReader;

class HigherRelabel : public RelabelSource {
 public:
  // block_counts: the world's counts when it has several (see EnvConfig), for Export's record.
  HigherRelabel(const GeneratorConfig& config, const Tokenizer& tokenizer, const ReplayBuffer& replay, uint64_t seed,
                std::vector<int> block_counts = {});
  ~HigherRelabel() override;

  // Starts from a pretrained generator's network bytes: the source is active at once.
  void LoadGenerator(const std::string& network_bytes);
  // The pretrained generator's own training pairs (of any block counts): rehearsal_share of
  // every retraining batch comes from them. Pairs whose text names a held-out goal are dropped
  // (the protocol), and so are scenes of more blocks than the run's; returns how many.
  int SetRehearsalPairs(const PairSet& pairs);
  // The rows of one retraining step: batch_size draws, each from the rehearsal pairs with
  // probability rehearsal_share (when there are some), else from the agent's training pairs.
  PairSet RetrainingBatch() { return RetrainingBatch(TrainingDraws()); }

  // A stored episode: a success becomes a training pair (and a checker positive), a failure a
  // checker negative; retrains on schedule; then, once active, describes the failure's states.
  void OnEpisodeStored(const EpisodeView& episode) override;
  // The labels made since the last call become visible to Choose and Reached.
  void Publish() override;
  // round_steps_per_work steps of a retraining round under way (the round ends at the target
  // accuracy or max_round_steps; the first one makes the source active).
  void Work() override;
  bool Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
              HindsightGoal* goal) override;
  // At the described state, and where the checker accepts it (checker_reward) or the generator
  // wrote the same text (consistent_reward).
  bool Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) override;
  // The goal the label parses as (-1: a text the grammar does not parse).
  int SaidGoalIndex(const EpisodeView& episode, const HindsightGoal& goal) override;

  void TakeIssued(std::vector<IssuedLabel>* labels) override;
  nlohmann::json Stats() const override;
  // Pairs, checker examples, both networks and the counters; labels are re-made on load.
  std::string Serialize() const override;
  void Deserialize(const std::string& bytes) override;  // throws std::runtime_error
  // RUN/generator/: the generator as a generator directory (for describe, or --generator).
  void Export(const std::string& run_dir) const override;

  bool active() const { return active_; }
  bool in_round() const { return in_round_; }
  int pairs() const { return pairs_.size(); }
  int rehearsal_pairs() const { return rehearsal_.size(); }
  int retrains() const { return retrains_; }
  const InstructionGenerator& generator() const { return generator_; }

 private:
  // The descriptions of one episode: its distinct label texts, and which of them the generator
  // wrote for each (from, state) pair it described (from is 0 unless describe_from is
  // "transition_start").
  struct EpisodeLabels {
    int64_t id = -1;
    int length = 0;
    std::vector<int32_t> tokens;   // distinct labels x token_length
    std::vector<int32_t> counts;   // per distinct label
    std::vector<int8_t> kinds;     // per distinct label: its goal kind from the grammar, -1 none
    std::vector<int16_t> goals;    // per distinct label: its goal's index from the grammar, -1 none
    // The labels of pair (from f, state s) are label[first[p] .. first[p+1]-1], p = f * (length + 1) + s.
    std::vector<uint32_t> first;   // (length + 1)^2 + 1 entries
    std::vector<uint8_t> label;    // indices of distinct labels
    std::vector<uint8_t> reached;  // checker_reward: distinct labels x (length + 1), from state 0
    int pair(int from, int state) const { return from * (length + 1) + state; }
    bool Has(int from, int state, int j) const;
  };
  static void PutLabels(std::string* out, const EpisodeLabels& labels);  // for Serialize
  static EpisodeLabels GetLabels(ByteReader* in);
  // A round: Train chunks of generator steps, then the checker's steps and the bookkeeping.
  void StartRound();
  void TrainRound(int steps);
  void FinishRound();
  // Labelling a stored episode: the (from, state) pairs to describe, their descriptions in one
  // batch, the candidates that pass the filters, and the labels stored by pair (and issued).
  struct DescribedPair {
    int from, state;
  };
  struct LabelCandidate {
    int row, k;     // description k of described pair `row`
    int8_t kind;    // its goal kind from the grammar, -1 none
    int16_t goal;   // its goal index from the grammar, -1 none
  };
  void Label(const EpisodeView& episode);
  std::vector<DescribedPair> PairsToDescribe(int T) const;
  Descriptions DescribePairs(const EpisodeView& episode, const std::vector<DescribedPair>& described);
  // May rewrite a description: a held-out goal said the other way round is said the training way.
  std::vector<LabelCandidate> KeptCandidates(const EpisodeView& episode, const std::vector<DescribedPair>& described,
                                             Descriptions* d);
  void StoreLabels(const EpisodeView& episode, const std::vector<DescribedPair>& described, const Descriptions& d,
                   const std::vector<LabelCandidate>& kept, EpisodeLabels* out);
  void LabelBacklog();  // every stored episode, when the generator becomes active or is reloaded
  // Whether the checker accepts each (from state, state, instruction ids) row of the episode.
  struct CheckerRow {
    int from, state;
    const int32_t* ids;
  };
  std::vector<uint8_t> CheckerAccepts(const EpisodeView& episode, const std::vector<CheckerRow>& rows);
  EpisodeLabels* Find(int64_t id);
  std::vector<int> TrainingRows(bool validation) const;
  // The agent's training rows, and by goal kind for balanced draws (kind -1, text that does not
  // parse, is its own group): fixed while a round's steps run, so found once per slice.
  struct Draws {
    std::vector<int> train;
    std::vector<std::vector<int>> by_kind;
    std::vector<int> present;  // the kinds (+1) that have rows
  };
  Draws TrainingDraws() const;
  PairSet RetrainingBatch(const Draws& draws);

  GeneratorConfig config_;
  const Tokenizer& tokenizer_;
  Readings readings_;                 // what the episodes' and a token decoder's texts say
  const InstructionTable phrasings_;  // every training phrasing of every goal, for paraphrase
  const ReplayBuffer& replay_;
  int observation_size_, token_length_;
  std::vector<int> block_counts_;
  InstructionGenerator generator_;
  AchievementChecker checker_;
  std::mt19937_64 rng_;
  PairSet pairs_;
  PairSet rehearsal_;                  // the pretrained generator's pairs, never trained on the agent
  std::vector<int64_t> pair_serials_;  // per pair: its number among all pairs ever (fixes its split)
  int64_t next_serial_ = 0;
  PairSet checker_examples_;          // (start, state, instruction); kinds hold the label 0/1
  int new_pairs_ = 0;                 // since the last retrain
  bool in_round_ = false;             // a retraining round under way
  int round_steps_ = 0;               // its generator steps so far
  bool active_ = false;
  int retrains_ = 0;
  double token_accuracy_ = 0;
  int64_t issued_ = 0, abstained_ = 0;
  double checker_accuracy_ = 0;       // on its recent training batches
  std::vector<EpisodeLabels> labels_;  // ring, by episode id
  std::vector<EpisodeLabels> pending_;  // made by OnEpisodeStored, not yet published
  int64_t backlog_end_ = 0;             // episodes below this id were described by LabelBacklog
  std::vector<IssuedLabel> issued_since_;
};

}  // namespace higher
