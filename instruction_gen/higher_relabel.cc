#include "instruction_gen/higher_relabel.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>

#include "base/bytes.h"
#include "base/random_state.h"
#include "envs/language.h"
#include "instruction_gen/offline.h"

namespace higher {
namespace {

constexpr int kRoundChunk = 50;           // training steps between accuracy checks in a round
constexpr int kMaxValidationRows = 512;   // pairs the token accuracy is measured on
constexpr int kMaxCheckerExamples = 50000;
constexpr int kEraseChunk = 2000;         // oldest rows dropped at once when a store is full
constexpr char kMagicWithSizes[] = "HIGHER-RELABEL/4";  // pairs of several block counts
constexpr char kMagic[] = "HIGHER-RELABEL/3";
constexpr char kMagicWithoutLabels[] = "HIGHER-RELABEL/2";  // before labels and the stream were kept
constexpr char kMagicWithoutRounds[] = "HIGHER-RELABEL/1";  // before rounds ran in slices

}  // namespace

HigherRelabel::HigherRelabel(const GeneratorConfig& config, const Tokenizer& tokenizer, const ReplayBuffer& replay,
                             uint64_t seed, std::vector<int> block_counts)
    : config_(config),
      tokenizer_(tokenizer),
      readings_(tokenizer),
      phrasings_(tokenizer, PhrasingSplit::kTrain),
      replay_(replay),
      observation_size_(replay.observation_size()),
      token_length_(replay.token_length()),
      block_counts_(std::move(block_counts)),
      generator_(config, replay.observation_size(), tokenizer.vocab_size(), replay.token_length(), seed),
      checker_(config, replay.observation_size(), tokenizer.vocab_size(), replay.token_length(), seed),
      rng_(seed * 0x2545F4914F6CDD1DULL + 3),
      pairs_(replay.observation_size(), replay.token_length()),
      rehearsal_(replay.observation_size(), replay.token_length()),
      checker_examples_(replay.observation_size(), replay.token_length()),
      labels_(replay.capacity() / 2 + 1) {
  generator_.SetTokenizer(tokenizer);
}

HigherRelabel::~HigherRelabel() = default;

void HigherRelabel::LoadGenerator(const std::string& network_bytes) {
  generator_.Deserialize(network_bytes);
  active_ = true;
}

int HigherRelabel::SetRehearsalPairs(const PairSet& pairs) {
  if (pairs.token_length != token_length_) throw std::runtime_error("rehearsal pairs are of another shape than this run makes");
  rehearsal_ = PairSet(observation_size_, token_length_);
  int dropped = 0;
  for (int i = 0; i < pairs.size(); ++i) {
    const ParseResult parsed = Parse(tokenizer_.Decode(pairs.ids(i), pairs.counts[i]));
    // Held-out goals stay out; so do scenes of more blocks than this run's rows hold.
    if ((parsed.ok && SplitOf(parsed.goal) != GoalSplit::kTrain) || pairs.row_size(i) > observation_size_) {
      ++dropped;
      continue;
    }
    rehearsal_.AddRow(pairs, i);
  }
  return dropped;
}

HigherRelabel::Draws HigherRelabel::TrainingDraws() const {
  Draws draws;
  draws.train = TrainingRows(false);
  draws.by_kind.resize(kNumGoalKinds + 1);
  for (int row : draws.train) draws.by_kind[pairs_.kinds[row] + 1].push_back(row);
  for (int k = 0; k <= kNumGoalKinds; ++k) {
    if (!draws.by_kind[k].empty()) draws.present.push_back(k);
  }
  return draws;
}

PairSet HigherRelabel::RetrainingBatch(const Draws& draws) {
  const std::vector<int>& train = draws.train;
  const std::vector<std::vector<int>>& by_kind = draws.by_kind;
  const std::vector<int>& present = draws.present;
  PairSet batch(observation_size_, token_length_);
  std::bernoulli_distribution rehearse(config_.rehearsal_share);
  for (int i = 0; i < config_.batch_size; ++i) {
    // (No draw without rehearsal pairs: a run from scratch keeps its random stream.)
    if (rehearsal_.size() > 0 && (train.empty() || rehearse(rng_))) {
      batch.AddRow(rehearsal_, std::uniform_int_distribution<int>(0, rehearsal_.size() - 1)(rng_));
    } else if (config_.balance_kinds) {
      const std::vector<int>& group = by_kind[present[std::uniform_int_distribution<size_t>(0, present.size() - 1)(rng_)]];
      batch.AddRow(pairs_, group[std::uniform_int_distribution<size_t>(0, group.size() - 1)(rng_)]);
    } else {
      batch.AddRow(pairs_, train[std::uniform_int_distribution<size_t>(0, train.size() - 1)(rng_)]);
    }
  }
  return batch;
}

std::vector<int> HigherRelabel::TrainingRows(bool validation) const {
  // Every k-th pair ever collected is held out, so a pair keeps its side as old ones drop.
  const int every = config_.validation_share > 0 ? std::max(2, static_cast<int>(std::lround(1 / config_.validation_share))) : 0;
  std::vector<int> rows;
  for (int i = 0; i < pairs_.size(); ++i) {
    const bool held_out = every > 0 && pair_serials_[i] % every == 0;
    if (held_out == validation) rows.push_back(i);
  }
  if (validation && rows.size() > kMaxValidationRows) rows.erase(rows.begin(), rows.end() - kMaxValidationRows);
  return rows;
}

void HigherRelabel::StartRound() {
  // No steps when there is nothing to train on or the generator is already good enough.
  in_round_ = true;
  round_steps_ = 0;
  const std::vector<int> train = TrainingRows(false);
  const std::vector<int> validation = TrainingRows(true);
  token_accuracy_ = generator_.TokenAccuracy(pairs_, validation.empty() ? train : validation);
  if (train.empty() || config_.max_round_steps == 0 || token_accuracy_ >= config_.target_accuracy) FinishRound();
}

void HigherRelabel::TrainRound(int steps) {
  // The generator: steps on the pairs as they are now, the held-out token accuracy measured
  // every kRoundChunk of them; the round ends at the target accuracy or max_round_steps.
  const Draws draws = TrainingDraws();
  const std::vector<int> validation = TrainingRows(true);
  const std::vector<int>& measured = validation.empty() ? draws.train : validation;
  std::vector<int> rows(config_.batch_size);
  std::iota(rows.begin(), rows.end(), 0);
  for (int step = 0; step < steps && in_round_; ++step) {
    generator_.TrainStep(RetrainingBatch(draws), rows);
    ++round_steps_;
    if (round_steps_ % kRoundChunk == 0 || round_steps_ >= config_.max_round_steps) {
      token_accuracy_ = generator_.TokenAccuracy(pairs_, measured);
      if (token_accuracy_ >= config_.target_accuracy || round_steps_ >= config_.max_round_steps) FinishRound();
    }
  }
}

void HigherRelabel::Work() {
  if (in_round_ && config_.round_steps_per_work > 0) TrainRound(config_.round_steps_per_work);
}

void HigherRelabel::FinishRound() {
  // The checker: balanced batches of the agent's own positives and negatives.
  if (config_.checker_abstain || config_.checker_reward) {
    std::vector<int> positives, negatives;
    for (int i = 0; i < checker_examples_.size(); ++i) (checker_examples_.kinds[i] ? positives : negatives).push_back(i);
    if (!positives.empty() && !negatives.empty()) {
      const int n = config_.batch_size;
      std::vector<float> starts(static_cast<size_t>(n) * observation_size_), states(starts.size()), labels(n);
      std::vector<int32_t> tokens(static_cast<size_t>(n) * token_length_);
      double correct = 0;
      int measured_rows = 0;
      for (int step = 0; step < config_.checker_steps; ++step) {
        for (int i = 0; i < n; ++i) {
          const std::vector<int>& side = i % 2 == 0 ? positives : negatives;
          const int row = side[std::uniform_int_distribution<size_t>(0, side.size() - 1)(rng_)];
          std::copy_n(checker_examples_.start(row), observation_size_, starts.data() + static_cast<size_t>(i) * observation_size_);
          std::copy_n(checker_examples_.end(row), observation_size_, states.data() + static_cast<size_t>(i) * observation_size_);
          std::copy_n(checker_examples_.ids(row), token_length_, tokens.data() + static_cast<size_t>(i) * token_length_);
          labels[i] = static_cast<float>(checker_examples_.kinds[row]);
        }
        // Accuracy on each batch before it trains on it: a held-out estimate for free.
        if (step + 10 >= config_.checker_steps) {
          std::vector<float> p(n);
          checker_.Probabilities(starts.data(), states.data(), tokens.data(), n, p.data());
          for (int i = 0; i < n; ++i) correct += (p[i] >= config_.checker_threshold) == (labels[i] > 0.5f);
          measured_rows += n;
        }
        checker_.TrainStep(starts.data(), states.data(), tokens.data(), labels.data(), n);
      }
      if (measured_rows > 0) checker_accuracy_ = correct / measured_rows;
    }
  }
  ++retrains_;
  new_pairs_ = 0;
  in_round_ = false;
  // The first round makes the source active: describe what the buffer holds already.
  if (!active_) {
    active_ = true;
    LabelBacklog();
  }
}

HigherRelabel::EpisodeLabels* HigherRelabel::Find(int64_t id) {
  EpisodeLabels& entry = labels_[static_cast<size_t>(id % static_cast<int64_t>(labels_.size()))];
  return entry.id == id ? &entry : nullptr;
}

void HigherRelabel::OnEpisodeStored(const EpisodeView& episode) {
  // What the agent's own reward says: a success is a pair and a positive, a failure a negative;
  // any state before the last one did not satisfy the instruction either. So described from
  // each transition's start, a success is a pair from each of its states before the last.
  const float* start = episode.state(0);
  const float* end = episode.state(episode.length);
  if (episode.terminated) {
    const ParseResult& own = readings_.Read(episode.tokens, episode.token_count).parsed;
    const int kind = own.ok ? static_cast<int>(own.goal.kind) : -1;  // -1: it does not parse
    const int last_from = config_.describe_from == "transition_start" ? episode.length - 1 : 0;
    for (int f = 0; f <= last_from; ++f) {
      pairs_.Add(episode.state(f), end, episode.tokens, episode.token_count, kind, episode.observation_size);
      pair_serials_.push_back(next_serial_++);
    }
    ++new_pairs_;
    if (pairs_.size() > config_.max_pairs) {
      const int drop = pairs_.size() - config_.max_pairs;
      pairs_.EraseFront(drop);
      pair_serials_.erase(pair_serials_.begin(), pair_serials_.begin() + drop);
    }
  }
  if (config_.checker_abstain || config_.checker_reward) {
    checker_examples_.Add(start, end, episode.tokens, episode.token_count, episode.terminated ? 1 : 0,
                          episode.observation_size);
    if (episode.length > 1) {
      const int t = std::uniform_int_distribution<int>(1, episode.length - 1)(rng_);
      checker_examples_.Add(start, episode.state(t), episode.tokens, episode.token_count, 0, episode.observation_size);
    }
    if (checker_examples_.size() > kMaxCheckerExamples + kEraseChunk) checker_examples_.EraseFront(kEraseChunk);
  }

  // The schedule: a round at min_pairs, then every retrain_every new pairs; it runs in slices
  // (Work) or, with round_steps_per_work 0, here at once.
  const bool due = !in_round_ && (active_ ? new_pairs_ >= config_.retrain_every
                                          : pairs_.size() >= config_.min_pairs && pairs_.size() > 0);
  if (due) {
    StartRound();
    if (config_.round_steps_per_work == 0 && in_round_) TrainRound(std::max(1, config_.max_round_steps));
  }
  // (A first round's backlog may have described this episode already.)
  if (active_ && episode.id >= backlog_end_) Label(episode);
}

void HigherRelabel::LabelBacklog() {
  const int64_t stored = replay_.episodes_stored();
  backlog_end_ = stored;
  for (int64_t id = std::max<int64_t>(0, stored - static_cast<int64_t>(labels_.size())); id < stored; ++id) {
    if (replay_.Valid(id)) Label(replay_.Episode(id));
  }
}

void HigherRelabel::Label(const EpisodeView& episode) {
  // HIGhER relabels failures (a success already carries a true instruction); label_successes
  // describes the states successes passed through as well.
  if ((episode.terminated && !config_.label_successes) || episode.length == 0) return;
  const std::vector<DescribedPair> described = PairsToDescribe(episode.length);
  Descriptions descriptions = DescribePairs(episode, described);
  const std::vector<LabelCandidate> kept = KeptCandidates(episode, described, &descriptions);
  EpisodeLabels entry;
  entry.id = episode.id;
  entry.length = episode.length;
  StoreLabels(episode, described, descriptions, kept, &entry);
  pending_.push_back(std::move(entry));  // visible to sampling at Publish()
}

std::vector<HigherRelabel::DescribedPair> HigherRelabel::PairsToDescribe(int T) const {
  // The (from, state) pairs to describe: from the episode's start, or from every transition's.
  std::vector<DescribedPair> described;
  const int last_from = config_.describe_from == "transition_start" ? T - 1 : 0;
  for (int f = 0; f <= last_from; ++f) {
    if (config_.label_states == "final") {
      described.push_back({f, T});
    } else {
      for (int s = f + 1; s <= T; ++s) described.push_back({f, s});
    }
  }
  return described;
}

Descriptions HigherRelabel::DescribePairs(const EpisodeView& episode, const std::vector<DescribedPair>& described) {
  // The episode's states in its own block count's size.
  const int n = static_cast<int>(described.size()), D = episode.observation_size;
  std::vector<float> starts(static_cast<size_t>(n) * D), states(starts.size());
  for (int i = 0; i < n; ++i) {
    std::copy_n(episode.state(described[i].from), D, starts.data() + static_cast<size_t>(i) * D);
    std::copy_n(episode.state(described[i].state), D, states.data() + static_cast<size_t>(i) * D);
  }
  if (config_.candidates == "beam") {
    return generator_.Beam(starts.data(), states.data(), n, config_.num_candidates, config_.num_candidates, D);
  }
  if (config_.candidates == "sample") {
    return generator_.Sample(starts.data(), states.data(), n, config_.num_candidates, rng_(), D);
  }
  return generator_.Greedy(starts.data(), states.data(), n, D);
}

std::vector<HigherRelabel::LabelCandidate> HigherRelabel::KeptCandidates(const EpisodeView& episode,
                                                                         const std::vector<DescribedPair>& described,
                                                                         Descriptions* d) {
  const int n = static_cast<int>(described.size()), L = token_length_;
  // Candidates that pass: a goal (not the empty "nothing achieved"), probable enough, not the
  // episode's own instruction's goal in any phrasing (it held at no described state of a
  // failure; at a success's end its own transition says it), not repeated,
  // not a held-out goal, parsed by the grammar (require_parse), and, with abstention, accepted
  // by the checker.
  std::vector<LabelCandidate> kept;
  const ParseResult own_goal = readings_.Read(episode.tokens, episode.token_count).parsed;
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < d->per_row; ++k) {
      ++issued_;
      int32_t* ids = d->tokens.data() + (static_cast<size_t>(i) * d->per_row + k) * L;
      // The goal decoder says which goal it wrote (in a phrasing the grammar reads back as it).
      ParseResult parsed;
      if (d->goals.empty()) {
        parsed = readings_.Read(ids, d->count(i, k)).parsed;
      } else if (const int32_t written = d->goals[static_cast<size_t>(i) * d->per_row + k]; written >= 0) {
        parsed.ok = true;
        parsed.goal = GoalFromIndex(written);
      }
      // A held-out goal whose fact is a training goal said the other way round ("B right of A"
      // for a held-out "A left of B") is said that way: the protocol keeps held-out goals out of
      // training, not the facts they share with training goals (oracle hindsight uses them too).
      if (parsed.ok && SplitOf(parsed.goal) != GoalSplit::kTrain && SplitOf(OtherWayRound(parsed.goal)) == GoalSplit::kTrain) {
        parsed.goal = OtherWayRound(parsed.goal);
        d->counts[static_cast<size_t>(i) * d->per_row + k] = tokenizer_.EncodePadded(Describe(parsed.goal), ids);
        if (!d->goals.empty()) d->goals[static_cast<size_t>(i) * d->per_row + k] = GoalIndex(parsed.goal);
      }
      const bool own = (parsed.ok && own_goal.ok && parsed.goal == own_goal.goal) ||
                       (d->count(i, k) == episode.token_count && std::equal(ids, ids + L, episode.tokens));
      bool repeated = false;
      for (int j = 0; j < k; ++j) repeated = repeated || std::equal(ids, ids + L, d->ids(i, j));
      // Held-out goals stay out of training (the grammar, not the oracle, tells which they are).
      const bool held_out = parsed.ok && SplitOf(parsed.goal) != GoalSplit::kTrain;
      const bool unparsed = config_.require_parse && !parsed.ok;
      const bool nothing = d->count(i, k) <= 2;  // BOS EOS: "nothing was achieved" is no goal
      if (own || repeated || held_out || unparsed || nothing || std::exp(d->log_prob(i, k)) < config_.min_probability) {
        ++abstained_;
        continue;
      }
      kept.push_back({i, k, static_cast<int8_t>(parsed.ok ? static_cast<int>(parsed.goal.kind) : -1),
                      static_cast<int16_t>(parsed.ok ? GoalIndex(parsed.goal) : -1)});
    }
  }
  if (config_.checker_abstain && !kept.empty()) {
    std::vector<CheckerRow> rows;
    for (const LabelCandidate& c : kept) rows.push_back({described[c.row].from, described[c.row].state, d->ids(c.row, c.k)});
    const std::vector<uint8_t> accepts = CheckerAccepts(episode, rows);
    std::vector<LabelCandidate> accepted;
    for (size_t j = 0; j < kept.size(); ++j) {
      if (accepts[j]) accepted.push_back(kept[j]);
    }
    abstained_ += static_cast<int64_t>(kept.size() - accepted.size());
    kept = accepted;
  }
  return kept;
}

void HigherRelabel::StoreLabels(const EpisodeView& episode, const std::vector<DescribedPair>& described,
                                const Descriptions& d, const std::vector<LabelCandidate>& kept, EpisodeLabels* out) {
  EpisodeLabels& entry = *out;
  const int T = episode.length, L = token_length_;
  // Store them by pair (rows are in pair order), each text once, and issue them for telemetry.
  // (An episode with more distinct texts than a label index holds keeps the first ones.)
  const int num_pairs = (T + 1) * (T + 1);
  entry.first.assign(num_pairs + 1, 0);
  for (const LabelCandidate& c : kept) {
    const int32_t* ids = d.ids(c.row, c.k);
    int j = 0;
    while (j < static_cast<int>(entry.counts.size()) && !std::equal(ids, ids + L, entry.tokens.data() + static_cast<size_t>(j) * L)) ++j;
    if (j == static_cast<int>(entry.counts.size())) {
      if (j > std::numeric_limits<uint8_t>::max()) continue;
      entry.tokens.insert(entry.tokens.end(), ids, ids + L);
      entry.counts.push_back(d.count(c.row, c.k));
      entry.kinds.push_back(c.kind);
      entry.goals.push_back(c.goal);
    }
    const DescribedPair& pair = described[c.row];
    entry.label.push_back(static_cast<uint8_t>(j));
    entry.first[entry.pair(pair.from, pair.state) + 1] += 1;
    issued_since_.push_back({episode.id, pair.state, pair.from, std::vector<int32_t>(ids, ids + d.count(c.row, c.k))});
  }
  for (int p = 1; p <= num_pairs; ++p) entry.first[p] += entry.first[p - 1];

  // The learned reward: where along the episode the checker accepts each description.
  const int distinct = static_cast<int>(entry.counts.size());
  if (config_.checker_reward && distinct > 0) {
    std::vector<CheckerRow> cells;  // label-major: (label j, state s) at j * (T + 1) + s
    for (int j = 0; j < distinct; ++j) {
      for (int s = 0; s <= T; ++s) cells.push_back({0, s, entry.tokens.data() + static_cast<size_t>(j) * L});
    }
    entry.reached = CheckerAccepts(episode, cells);
  }
}

bool HigherRelabel::EpisodeLabels::Has(int from, int state, int j) const {
  if (state <= from) return false;
  const int p = pair(from, state);
  return std::find(label.begin() + first[p], label.begin() + first[p + 1], j) != label.begin() + first[p + 1];
}

void HigherRelabel::Publish() {
  for (EpisodeLabels& entry : pending_) {
    labels_[static_cast<size_t>(entry.id % static_cast<int64_t>(labels_.size()))] = std::move(entry);
  }
  pending_.clear();
}

std::vector<uint8_t> HigherRelabel::CheckerAccepts(const EpisodeView& episode, const std::vector<CheckerRow>& rows) {
  // One batch of (from state, state, instruction) rows.
  const size_t n = rows.size();
  std::vector<float> starts(n * observation_size_), states(starts.size()), p(n);
  std::vector<int32_t> ids(n * token_length_);
  for (size_t j = 0; j < n; ++j) {
    std::copy_n(episode.state(rows[j].from), observation_size_, starts.data() + j * observation_size_);
    std::copy_n(episode.state(rows[j].state), observation_size_, states.data() + j * observation_size_);
    std::copy_n(rows[j].ids, token_length_, ids.data() + j * token_length_);
  }
  checker_.Probabilities(starts.data(), states.data(), ids.data(), static_cast<int>(n), p.data());
  std::vector<uint8_t> accepts(n);
  for (size_t j = 0; j < n; ++j) accepts[j] = p[j] >= config_.checker_threshold;
  return accepts;
}

bool HigherRelabel::Choose(const EpisodeView& episode, int from_state, int goal_state, std::mt19937_64& rng,
                           HindsightGoal* goal) {
  const EpisodeLabels* entry = Find(episode.id);
  if (entry == nullptr) return false;
  // With final-state labels every relabel describes the last state.
  const int T = entry->length;
  int s = config_.label_states == "final" ? T : goal_state;
  if (s <= from_state || s > T) return false;
  // The labels of the transition's own start, or of the episode's.
  const int from = config_.describe_from == "transition_start" ? from_state : 0;

  // A goal that already holds where the transition starts teaches nothing (as with the oracle).
  // Described from the transition's start, none does; from the episode's, those the reward says
  // hold there are left out. (A pair has at most num_candidates labels: no allocation here, in
  // the sampling loop.)
  std::array<int, kMaxNumCandidates> open;
  int num_open = 0;
  auto find_open = [&](int state) {
    const int p = entry->pair(from, state);
    num_open = 0;
    for (uint32_t m = entry->first[p]; m < entry->first[p + 1]; ++m) {
      const int j = entry->label[m];
      const bool held = config_.checker_reward      ? entry->reached[static_cast<size_t>(j) * (T + 1) + from_state] != 0
                        : config_.consistent_reward ? entry->Has(from, from_state, j)
                                                    : false;
      if (!held) open[num_open++] = j;
    }
  };
  find_open(s);
  // redraw_goal_state: where the generator said nothing for the goal state, the next later
  // state (cyclically, from a random one) that it did describe.
  if (num_open == 0 && config_.redraw_goal_state && config_.label_states != "final") {
    const int later = T - from_state, offset = std::uniform_int_distribution<int>(0, later - 1)(rng);
    for (int k = 0; k < later && num_open == 0; ++k) {
      s = from_state + 1 + (offset + k) % later;
      find_open(s);
    }
  }
  if (num_open == 0) return false;
  // A label, or (balance_label_kinds) a goal kind first, uniformly among the open labels', then
  // a label of it.
  if (config_.balance_label_kinds) {
    std::array<bool, kNumGoalKinds + 1> present{};  // at kind + 1 (-1: text that does not parse)
    int kinds = 0;
    for (int i = 0; i < num_open; ++i) {
      kinds += !present[entry->kinds[open[i]] + 1];
      present[entry->kinds[open[i]] + 1] = true;
    }
    int pick = std::uniform_int_distribution<int>(0, kinds - 1)(rng), kind = -1;
    while (pick >= 0) pick -= present[++kind];
    int of_kind = 0;
    for (int i = 0; i < num_open; ++i) {
      if (entry->kinds[open[i]] + 1 == kind) open[of_kind++] = open[i];
    }
    num_open = of_kind;
  }
  const int label = open[std::uniform_int_distribution<int>(0, num_open - 1)(rng)];
  goal->tokens = entry->tokens.data() + static_cast<size_t>(label) * token_length_;
  goal->token_count = entry->counts[label];
  // paraphrase: the label's goal in a training phrasing drawn for this transition.
  if (config_.paraphrase && entry->goals[label] >= 0) {
    const Goal said = GoalFromIndex(entry->goals[label]);
    const int phrasing = std::uniform_int_distribution<int>(0, phrasings_.phrasings(said) - 1)(rng);
    goal->tokens = phrasings_.Tokens(said, phrasing, &goal->token_count);
  }
  goal->goal_state = s;
  goal->label = static_cast<int64_t>(from) << 8 | label;
  return true;
}

bool HigherRelabel::Reached(const EpisodeView& episode, const HindsightGoal& goal, int state) {
  if (state == goal.goal_state) return true;
  const EpisodeLabels* entry = Find(episode.id);
  if (entry == nullptr) return false;
  const int from = static_cast<int>(goal.label >> 8), label = static_cast<int>(goal.label & 0xFF);
  if (config_.checker_reward) return entry->reached[static_cast<size_t>(label) * (entry->length + 1) + state] != 0;
  // The generator's own reward: the label holds wherever it wrote the same text for that state.
  return config_.consistent_reward && entry->Has(from, state, label);
}

int HigherRelabel::SaidGoalIndex(const EpisodeView& episode, const HindsightGoal& goal) {
  const EpisodeLabels* entry = Find(episode.id);
  return entry == nullptr ? -1 : entry->goals[static_cast<size_t>(goal.label & 0xFF)];
}

void HigherRelabel::TakeIssued(std::vector<IssuedLabel>* labels) {
  labels->insert(labels->end(), issued_since_.begin(), issued_since_.end());
  issued_since_.clear();
}

nlohmann::json HigherRelabel::Stats() const {
  nlohmann::json stats = {{"generator_pairs", pairs_.size()},
                          {"generator_active", active_},
                          {"generator_retrains", retrains_},
                          {"generator_steps", generator_.steps()},
                          {"generator_token_accuracy", token_accuracy_},
                          {"generator_abstained_share", issued_ > 0 ? static_cast<double>(abstained_) / issued_ : 0.0}};
  if (config_.checker_abstain || config_.checker_reward) {
    stats["checker_examples"] = checker_examples_.size();
    stats["checker_accuracy"] = checker_accuracy_;
  }
  return stats;
}

// One episode's labels, as they were made (by the generator of that time).
void HigherRelabel::PutLabels(std::string* out, const EpisodeLabels& labels) {
  PutValue(out, labels.id);
  PutValue(out, static_cast<int32_t>(labels.length));
  PutVector(out, labels.tokens);
  PutVector(out, labels.counts);
  PutVector(out, labels.kinds);
  PutVector(out, labels.goals);
  PutVector(out, labels.first);
  PutVector(out, labels.label);
  PutVector(out, labels.reached);
}

HigherRelabel::EpisodeLabels HigherRelabel::GetLabels(ByteReader* in) {
  EpisodeLabels labels;
  labels.id = in->Get<int64_t>();
  labels.length = in->Get<int32_t>();
  in->GetVector(&labels.tokens);
  in->GetVector(&labels.counts);
  in->GetVector(&labels.kinds);
  in->GetVector(&labels.goals);
  in->GetVector(&labels.first);
  in->GetVector(&labels.label);
  in->GetVector(&labels.reached);
  return labels;
}

std::string HigherRelabel::Serialize() const {
  // A run of one block count writes the bytes it always wrote.
  const bool with_sizes = !pairs_.sizes.empty() || !checker_examples_.sizes.empty();
  std::string out(with_sizes ? kMagicWithSizes : kMagic);
  PutPairs(&out, pairs_, with_sizes);
  PutVector(&out, pair_serials_);
  PutPairs(&out, checker_examples_, with_sizes);
  PutValue(&out, next_serial_);
  PutValue(&out, static_cast<int32_t>(new_pairs_));
  PutValue(&out, static_cast<uint8_t>(active_));
  PutValue(&out, static_cast<int32_t>(retrains_));
  PutValue(&out, token_accuracy_);
  PutValue(&out, issued_);
  PutValue(&out, abstained_);
  PutValue(&out, checker_accuracy_);
  PutValue(&out, static_cast<uint8_t>(in_round_));
  PutValue(&out, static_cast<int32_t>(round_steps_));
  PutString(&out, generator_.Serialize());
  PutString(&out, checker_.Serialize());
  // The labels as they were made and the random streams, so that a resumed run goes on exactly.
  PutString(&out, RngState(rng_));
  PutString(&out, generator_.AugmentState());
  PutValue(&out, backlog_end_);
  PutValue(&out, static_cast<uint64_t>(labels_.size()));
  for (const EpisodeLabels& labels : labels_) PutLabels(&out, labels);
  PutValue(&out, static_cast<uint64_t>(pending_.size()));
  for (const EpisodeLabels& labels : pending_) PutLabels(&out, labels);
  return out;
}

void HigherRelabel::Deserialize(const std::string& bytes) {
  const bool with_sizes = bytes.compare(0, std::strlen(kMagicWithSizes), kMagicWithSizes) == 0;
  const bool with_labels = with_sizes || bytes.compare(0, std::strlen(kMagic), kMagic) == 0;
  const bool with_rounds = with_labels || bytes.compare(0, std::strlen(kMagicWithoutLabels), kMagicWithoutLabels) == 0;
  if (!with_rounds && bytes.compare(0, std::strlen(kMagicWithoutRounds), kMagicWithoutRounds) != 0) {
    throw std::runtime_error("not relabel state (bad magic)");
  }
  ByteReader in(bytes, std::strlen(kMagic), "relabel state bytes");
  GetPairs(&in, &pairs_, with_sizes);
  in.GetVector(&pair_serials_);
  GetPairs(&in, &checker_examples_, with_sizes);
  if (pair_serials_.size() != static_cast<size_t>(pairs_.size())) throw std::runtime_error("relabel state is inconsistent");
  next_serial_ = in.Get<int64_t>();
  new_pairs_ = in.Get<int32_t>();
  active_ = in.Get<uint8_t>() != 0;
  retrains_ = in.Get<int32_t>();
  token_accuracy_ = in.Get<double>();
  issued_ = in.Get<int64_t>();
  abstained_ = in.Get<int64_t>();
  checker_accuracy_ = in.Get<double>();
  in_round_ = with_rounds && in.Get<uint8_t>() != 0;
  round_steps_ = with_rounds ? in.Get<int32_t>() : 0;
  generator_.Deserialize(in.GetString());
  checker_.Deserialize(in.GetString());
  issued_since_.clear();
  if (with_labels) {
    if (!SetRngState(in.GetString(), &rng_)) throw std::runtime_error("relabel state: bad random stream");
    generator_.SetAugmentState(in.GetString());
    backlog_end_ = in.Get<int64_t>();
    const uint64_t stored = in.Get<uint64_t>();
    if (stored != labels_.size()) throw std::runtime_error("relabel state: labels for another replay capacity");
    for (EpisodeLabels& labels : labels_) labels = GetLabels(&in);
    pending_.resize(in.Get<uint64_t>());
    for (EpisodeLabels& labels : pending_) labels = GetLabels(&in);
    return;
  }
  // Older state without labels: describe the buffer's episodes again with the restored generator.
  if (active_) LabelBacklog();
}

void HigherRelabel::Export(const std::string& run_dir) const {
  EnvConfig env;
  env.num_blocks = BlockCountOf(observation_size_);
  env.block_counts = block_counts_;
  SaveGeneratorDir(run_dir + "/generator", config_, env, tokenizer_, generator_, Stats());
}

}  // namespace higher
