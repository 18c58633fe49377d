#include "instruction_gen/models.h"

#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <functional>
#include <mutex>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>

#include "agent/adam_in_one_pass.h"
#include "agent/readings.h"
#include "agent/relabel.h"
#include "base/random_state.h"
#include "envs/goal.h"
#include "envs/language.h"
#include "instruction_gen/generator_net.h"
#include "instruction_gen/goal_kernel.h"
#include "tokenizer/tokenizer.h"

namespace higher {

void PairSet::Add(const float* start, const float* end, const int32_t* ids, int count, int kind, int row_size) {
  if (row_size == 0) row_size = observation_size;
  if (row_size > observation_size) throw std::logic_error("a pair larger than its set's rows");
  // At the first smaller row, the rows before it get their size (observation_size).
  if (row_size != observation_size && sizes.empty()) sizes.assign(counts.size(), static_cast<int16_t>(observation_size));
  for (const auto& [from, to] : {std::pair{start, &starts}, std::pair{end, &ends}}) {
    to->insert(to->end(), from, from + row_size);
    to->resize(to->size() + (observation_size - row_size), 0.0f);
  }
  tokens.insert(tokens.end(), ids, ids + token_length);
  counts.push_back(count);
  kinds.push_back(static_cast<int8_t>(kind));
  if (!sizes.empty() || row_size != observation_size) sizes.push_back(static_cast<int16_t>(row_size));
}

std::vector<std::vector<int>> RowsBySize(const PairSet& pairs, const std::vector<int>& rows) {
  if (pairs.sizes.empty()) return {rows};
  std::vector<std::vector<int>> groups;
  std::vector<int> group_sizes;
  for (int row : rows) {
    const int size = pairs.row_size(row);
    const size_t g = std::find(group_sizes.begin(), group_sizes.end(), size) - group_sizes.begin();
    if (g == group_sizes.size()) group_sizes.push_back(size), groups.emplace_back();
    groups[g].push_back(row);
  }
  return groups;
}

void PairSet::EraseFront(int n) {
  n = std::min(n, size());
  starts.erase(starts.begin(), starts.begin() + static_cast<size_t>(n) * observation_size);
  ends.erase(ends.begin(), ends.begin() + static_cast<size_t>(n) * observation_size);
  tokens.erase(tokens.begin(), tokens.begin() + static_cast<size_t>(n) * token_length);
  counts.erase(counts.begin(), counts.begin() + n);
  kinds.erase(kinds.begin(), kinds.begin() + n);
  if (!sizes.empty()) sizes.erase(sizes.begin(), sizes.begin() + n);
}

namespace {

// Float rows as a [n, width] tensor (a copy: the caller's memory may go away).
torch::Tensor Rows(const float* data, int n, int width) {
  return torch::from_blob(const_cast<float*>(data), {n, width}, torch::kFloat32).clone();
}

torch::Tensor TokenRows(const int32_t* data, int n, int width) {
  return torch::from_blob(const_cast<int32_t*>(data), {n, width}, torch::kInt32).to(torch::kInt64);
}

std::string ArchiveBytes(const torch::nn::Module& module, const torch::optim::Adam& optimizer, int64_t steps) {
  torch::serialize::OutputArchive archive, network, adam;
  module.save(network);
  optimizer.save(adam);
  archive.write("network", network);
  archive.write("optimizer", adam);
  archive.write("steps", torch::tensor(steps, torch::kInt64));
  std::ostringstream out;
  archive.save_to(out);
  return out.str();
}

// Loads network and optimizer bytes, refusing parameters of other shapes than the module's.
int64_t LoadArchive(const std::string& bytes, const char* what, torch::nn::Module* module,
                    torch::optim::Adam* optimizer) {
  try {
    std::istringstream in(bytes);
    torch::serialize::InputArchive archive, network, adam;
    archive.load_from(in);
    archive.read("network", network);
    archive.read("optimizer", adam);
    std::vector<std::vector<int64_t>> shapes;
    for (const auto& parameter : module->parameters()) shapes.push_back(parameter.sizes().vec());
    module->load(network);
    const auto loaded = module->parameters();
    for (size_t i = 0; i < shapes.size(); ++i) {
      if (loaded[i].sizes().vec() != shapes[i]) {
        throw std::runtime_error(std::string(what) + " has other shapes than this config makes (parameter " +
                                 std::to_string(i) + ")");
      }
    }
    optimizer->load(adam);
    torch::Tensor steps;
    archive.read("steps", steps);
    return steps.item<int64_t>();
  } catch (const c10::Error& e) {
    // torch's message has a C++ backtrace after its first line: keep the first line.
    const std::string message = e.what();
    throw std::runtime_error(std::string(what) + " does not load: " + message.substr(0, message.find('\n')));
  }
}

// Flat instruction code (every position's embedding through one layer), then an MLP over the
// state pair whose layers the code FiLM-conditions (relations need colour-selected features).
class CheckerNetImpl : public torch::nn::Module {
 public:
  CheckerNetImpl(const GeneratorConfig& c, int observation_size, int vocab_size, int token_length) : hidden_(c.hidden) {
    embedding_ = register_module(
        "embedding", torch::nn::Embedding(torch::nn::EmbeddingOptions(vocab_size, c.embedding_dim).padding_idx(0)));
    code_ = register_module("code", torch::nn::Linear(token_length * c.embedding_dim, c.hidden));
    layer1_ = register_module("layer1", torch::nn::Linear(3 * observation_size + c.hidden, c.hidden));
    layer2_ = register_module("layer2", torch::nn::Linear(c.hidden, c.hidden));
    film1_ = register_module("film1", torch::nn::Linear(c.hidden, 2 * c.hidden));
    film2_ = register_module("film2", torch::nn::Linear(c.hidden, 2 * c.hidden));
    output_ = register_module("output", torch::nn::Linear(c.hidden, 1));
  }
  // -> logits [B]
  torch::Tensor forward(const torch::Tensor& pair, const torch::Tensor& tokens) {
    const torch::Tensor code = torch::relu(code_->forward(embedding_->forward(tokens).flatten(1)));
    auto film = [&](const torch::Tensor& x, const torch::Tensor& parameters) {
      const auto halves = parameters.chunk(2, 1);
      return torch::relu(x * (1 + halves[0]) + halves[1]);
    };
    torch::Tensor x = film(layer1_->forward(torch::cat({pair, code}, 1)), film1_->forward(code));
    x = film(layer2_->forward(x), film2_->forward(code));
    return output_->forward(x).squeeze(1);
  }

 private:
  int hidden_;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::Linear code_{nullptr}, layer1_{nullptr}, layer2_{nullptr}, film1_{nullptr}, film2_{nullptr},
      output_{nullptr};
};
TORCH_MODULE(CheckerNet);

}  // namespace

// Log-probabilities of the next token [B, V] from decoder logits [B, 1, V]: padding and BOS are
// never generated, and the last position can only be EOS, so every description ends in time.
torch::Tensor NextTokenLogProbs(const torch::Tensor& logits, int position, int token_length) {
  torch::Tensor masked = logits.squeeze(1).clone();
  if (position == token_length - 1) {
    const torch::Tensor eos = masked.select(1, kEosId).clone();
    masked.fill_(-INFINITY);
    masked.select(1, kEosId).copy_(eos);
  } else {
    masked.select(1, kPadId).fill_(-INFINITY);
    masked.select(1, kBosId).fill_(-INFINITY);
  }
  return torch::log_softmax(masked, 1);
}

// The goal decoder's candidates in a scene of n blocks, in GoalLogits' order: per ordered pair
// of blocks a relation each, then "near"; per block a region each; with describe_nothing, last,
// "nothing was achieved".
struct GoalCandidates {
  int blocks;
  bool with_nothing;

  int pairs() const { return blocks * (blocks - 1); }
  int goals() const { return pairs() * kScoresPerPair + blocks * kNumRegions; }
  int size() const { return goals() + (with_nothing ? 1 : 0); }
  bool is_nothing(int candidate) const { return candidate == goals(); }
  // Ordered pair p's blocks, in GeneratorNetImpl's order: (0,1), (0,2), ..., (1,0), ...
  std::pair<int, int> PairBlocks(int p) const {
    const int first = p / (blocks - 1), rest = p % (blocks - 1);
    return {first, rest < first ? rest : rest + 1};
  }
  int PairIndex(int first, int second) const { return first * (blocks - 1) + (second < first ? second : second - 1); }
  // The colour of each block slot of an observation.
  std::vector<Color> SlotColours(const float* observation) const {
    std::vector<Color> colours(blocks);
    for (int b = 0; b < blocks; ++b) {
      const float* one_hot = observation + b * kFloatsPerBlock + 2;
      colours[b] = static_cast<Color>(std::max_element(one_hot, one_hot + kNumColors) - one_hot);
    }
    return colours;
  }
  Goal CandidateGoal(int candidate, const std::vector<Color>& colours) const {
    const int pair_scores = pairs() * kScoresPerPair;
    if (candidate >= pair_scores) {
      const int block = (candidate - pair_scores) / kNumRegions;
      return Goal::MakeRegion(colours[block], static_cast<Region>((candidate - pair_scores) % kNumRegions));
    }
    const auto [first, second] = PairBlocks(candidate / kScoresPerPair);
    const int score = candidate % kScoresPerPair;
    if (score == kNumRelations) return Goal::MakeNear(colours[first], colours[second]);
    return Goal::MakeRelation(colours[first], static_cast<Relation>(score), colours[second]);
  }
  // The candidates that say a goal: its own and the same fact said the other way round
  // ("A left of B" is "B right of A"; "near" is symmetric). Empty when the scene lacks a block.
  std::vector<int> CandidatesOf(const Goal& goal, const std::vector<Color>& colours) const {
    auto slot = [&](Color c) { return static_cast<int>(std::find(colours.begin(), colours.end(), c) - colours.begin()); };
    const int s = slot(goal.subject), r = slot(goal.reference);
    if (s >= blocks) return {};
    if (goal.kind == GoalKind::kRegion) {
      return {pairs() * kScoresPerPair + s * kNumRegions + static_cast<int>(goal.region)};
    }
    if (r >= blocks || r == s) return {};
    const int own = PairIndex(s, r) * kScoresPerPair +
                    (goal.kind == GoalKind::kNear ? kNumRelations : static_cast<int>(goal.relation));
    return {own, Reverse(own)};
  }
  // The candidate that says the same fact the other way round: "A left of B" for "B right of
  // A", "B near A" for "A near B"; a region candidate itself.
  int Reverse(int candidate) const {
    const int k = kScoresPerPair, score = candidate % k;
    if (candidate >= pairs() * k) return candidate;
    const auto [first, second] = PairBlocks(candidate / k);
    // Colours stand in for the slots: only the relation's inverse is read.
    const int inverse = score == kNumRelations ? score
                        : static_cast<int>(OtherWayRound(Goal::MakeRelation(Color::kRed, static_cast<Relation>(score),
                                                                            Color::kGreen)).relation);
    return PairIndex(second, first) * k + inverse;
  }
};

// ---- the generator ----

struct InstructionGenerator::Impl {
  GeneratorConfig config;
  int observation_size, vocab_size, token_length;
  GeneratorNet net{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer;
  int64_t steps = 0;

  std::vector<int32_t> colour_tokens;  // empty: no colour augmentation
  std::mt19937_64 augment_rng;
  // The goal decoder's language: the tokenizer that reads the pairs' texts, and every training
  // phrasing of every goal in its ids.
  const Tokenizer* tokenizer = nullptr;
  std::unique_ptr<InstructionTable> phrasings;
  // The pairs' texts as read, for the targets of every training step (a const method's memo: one
  // generator is used by one thread at a time).
  mutable std::unique_ptr<Readings> readings;
  // The goal decoder's parameters in GoalTensor's order, for its kernel (goal_kernel.h), and the
  // kernel's buffers.
  GoalLayout goal_layout;
  std::vector<torch::Tensor> goal_parameters;
  GoalForward goal_forward;
  GoalScratch goal_scratch;
  std::vector<float> goal_d_logits;

  bool goal_decoder() const { return config.decoder == "goal"; }
  // Rows of row_size floats, 0 standing for the generator's own observation size.
  int RowSize(int row_size) const { return row_size > 0 ? row_size : observation_size; }
  // A start state's hash: it picks the phrasings and the ways round of the row's descriptions.
  static uint64_t StartHash(const float* start, int row_size) {
    return std::hash<std::string>{}(std::string(reinterpret_cast<const char*>(start), row_size * sizeof(float)));
  }
  GoalCandidates Candidates(int row_size) const { return {BlockCountOf(row_size), config.describe_nothing}; }
  // [rows, candidates] for rows of one block count: 1 where a candidate says the row's
  // instruction, or "nothing" for an empty one (none when its text does not parse or names a
  // block the scene lacks, or is empty without describe_nothing: such rows do not train the goal
  // decoder). `trained` gets how many rows have one.
  std::vector<uint8_t> GoalTargets(const PairSet& pairs, const std::vector<int>& rows, int* trained) const {
    if (tokenizer == nullptr) throw std::logic_error("the goal decoder needs SetTokenizer");
    const GoalCandidates candidates = Candidates(pairs.row_size(rows.front()));
    const int C = candidates.size();
    std::vector<uint8_t> targets(rows.size() * C, 0);
    *trained = 0;
    for (size_t i = 0; i < rows.size(); ++i) {
      uint8_t* row = targets.data() + i * C;
      const Reading& reading = readings->Read(pairs.ids(rows[i]), pairs.counts[rows[i]]);
      if (reading.text.empty() && config.describe_nothing) row[candidates.goals()] = 1;
      const ParseResult& parsed = reading.parsed;
      if (parsed.ok) {
        for (int c : candidates.CandidatesOf(parsed.goal, candidates.SlotColours(pairs.start(rows[i])))) row[c] = 1;
      }
      *trained += std::any_of(row, row + C, [](uint8_t t) { return t != 0; });
    }
    return targets;
  }
  // The goal decoder's parameters, in GoalTensor's order (undefined where absent).
  GoalWeights GoalWeightPointers() const {
    GoalWeights weights{};
    for (int t = 0; t < kNumGoalTensors; ++t) {
      if (goal_parameters[t].defined()) weights[t] = goal_parameters[t].data_ptr<float>();
    }
    return weights;
  }
  // Scores [rows, candidates] of rows of one block count into goal_forward.logits.
  void GoalScoresOf(const float* starts, const float* states, int n, int row_size) {
    GoalScores(goal_layout, GoalWeightPointers(), starts, states, n, row_size, &goal_forward);
  }
  // The goal decoder's descriptions: for each row `chosen` candidates [n, k], written in a
  // training phrasing that depends on the goal and the row's start state only, so that one
  // episode's states get the same text for the same goal (consistent_reward compares texts).
  Descriptions WriteGoals(const float* starts, int n, int row_size, const torch::Tensor& chosen,
                          const torch::Tensor& log_probs) const {
    const int k = static_cast<int>(chosen.size(1)), L = token_length;
    const GoalCandidates candidates = Candidates(row_size);
    Descriptions out{n, k, L, std::vector<int32_t>(static_cast<size_t>(n) * k * L, kPadId), std::vector<int32_t>(n * k),
                     std::vector<float>(n * k), std::vector<int32_t>(n * k, -1)};
    const auto chosen_a = chosen.accessor<int64_t, 2>();
    const auto log_a = log_probs.accessor<float, 2>();
    for (int i = 0; i < n; ++i) {
      const float* start = starts + static_cast<size_t>(i) * row_size;
      const uint64_t start_hash = StartHash(start, row_size);
      const std::vector<Color> colours = candidates.SlotColours(start);
      for (int j = 0; j < k; ++j) {
        const int candidate = static_cast<int>(chosen_a[i][j]);
        out.log_probs[i * k + j] = log_a[i][candidate];
        if (candidates.is_nothing(candidate)) {  // the empty description
          out.tokens[(static_cast<size_t>(i) * k + j) * L] = kBosId;
          out.tokens[(static_cast<size_t>(i) * k + j) * L + 1] = kEosId;
          out.counts[i * k + j] = 2;
          continue;
        }
        const Goal goal = candidates.CandidateGoal(candidate, colours);
        const int goal_index = GoalIndex(goal);
        out.goals[i * k + j] = goal_index;
        const int phrasing = static_cast<int>((start_hash ^ (goal_index * 0x9E3779B97F4A7C15ULL)) % phrasings->phrasings(goal));
        int count = 0;
        const int32_t* ids = phrasings->Tokens(goal, phrasing, &count);
        std::copy_n(ids, L, out.tokens.data() + (static_cast<size_t>(i) * k + j) * L);
        out.counts[i * k + j] = count;
      }
    }
    return out;
  }
  // Log-probabilities of the facts of n (start, state) rows, [n, candidates]: a relation or
  // "near" has the probability of both ways of saying it, and only one way is open, the one the
  // row's start state picks (the other is -inf). So one episode says one fact one way at all its
  // states (consistent_reward compares texts), and the choice between facts is not split
  // between their two ways.
  torch::Tensor GoalLogProbs(const float* starts, const float* states, int n, int row_size) {
    torch::NoGradGuard no_grad;
    if (phrasings == nullptr) throw std::logic_error("the goal decoder needs SetTokenizer");
    const GoalCandidates candidates = Candidates(row_size);
    const int C = candidates.size();
    GoalScoresOf(starts, states, n, row_size);
    const torch::Tensor views =
        torch::log_softmax(torch::from_blob(goal_forward.logits.data(), {n, C}, torch::kFloat32), 1);
    std::vector<int64_t> reverse(C);
    for (int c = 0; c < C; ++c) reverse[c] = candidates.Reverse(c);
    const torch::Tensor reverse_index = torch::tensor(reverse, torch::kInt64);
    const torch::Tensor reversed = views.index_select(1, reverse_index);
    torch::Tensor open = torch::ones({n, C}, torch::kBool);
    auto open_a = open.accessor<bool, 2>();
    for (int i = 0; i < n; ++i) {
      const uint64_t hash = StartHash(starts + static_cast<size_t>(i) * row_size, row_size);
      for (int c = 0; c < C; ++c) {
        if (reverse[c] == c) continue;
        const int fact = std::min<int>(c, static_cast<int>(reverse[c]));
        const bool first_way = ((hash >> (fact % 61)) & 1) == 0;
        open_a[i][c] = (c == fact) == first_way;
      }
    }
    const torch::Tensor is_region = reverse_index.eq(torch::arange(C)).unsqueeze(0);
    const torch::Tensor facts = torch::where(is_region, views, torch::logaddexp(views, reversed));
    return facts.masked_fill(open.logical_not(), -INFINITY);
  }

  // Pair rows of one block count, copied: starts and ends [n, D] and ids [n, L]; `augment`
  // permutes colours.
  struct GatheredRows {
    std::vector<float> starts, ends;
    std::vector<int32_t> ids;
  };
  GatheredRows GatherRows(const PairSet& pairs, const std::vector<int>& rows, bool augment) {
    const int n = static_cast<int>(rows.size()), D = pairs.row_size(rows.front());
    GatheredRows gathered{std::vector<float>(static_cast<size_t>(n) * D), std::vector<float>(static_cast<size_t>(n) * D),
                          std::vector<int32_t>(static_cast<size_t>(n) * token_length)};
    std::vector<float>& starts = gathered.starts;
    std::vector<float>& ends = gathered.ends;
    std::vector<int32_t>& ids = gathered.ids;
    const int num_blocks = BlockCountOf(D);
    std::array<int, kNumColors> permutation;
    for (int i = 0; i < n; ++i) {
      float* start = starts.data() + static_cast<size_t>(i) * D;
      float* end = ends.data() + static_cast<size_t>(i) * D;
      int32_t* row_ids = ids.data() + static_cast<size_t>(i) * token_length;
      std::copy_n(pairs.start(rows[i]), D, start);
      std::copy_n(pairs.end(rows[i]), D, end);
      std::copy_n(pairs.ids(rows[i]), token_length, row_ids);
      if (!augment || colour_tokens.empty()) continue;
      // Colour c becomes permutation[c], in both states and in the words.
      std::iota(permutation.begin(), permutation.end(), 0);
      std::shuffle(permutation.begin(), permutation.end(), augment_rng);
      for (float* state : {start, end}) {
        for (int b = 0; b < num_blocks; ++b) {
          float* one_hot = state + b * kFloatsPerBlock + 2;
          std::array<float, kNumColors> old;
          std::copy_n(one_hot, kNumColors, old.begin());
          for (int c = 0; c < kNumColors; ++c) one_hot[permutation[c]] = old[c];
        }
      }
      for (int p = 0; p < token_length; ++p) {
        for (int c = 0; c < kNumColors; ++c) {
          if (row_ids[p] == colour_tokens[c]) {
            row_ids[p] = colour_tokens[permutation[c]];
            break;
          }
        }
      }
    }
    return gathered;
  }
  // The same rows as tensors: state pairs [n, 3D] and tokens [n, L].
  void Gather(const PairSet& pairs, const std::vector<int>& rows, bool augment, torch::Tensor* pair,
              torch::Tensor* tokens) {
    const int n = static_cast<int>(rows.size()), D = pairs.row_size(rows.front());
    const GatheredRows gathered = GatherRows(pairs, rows, augment);
    *pair = StatePair(Rows(gathered.starts.data(), n, D), Rows(gathered.ends.data(), n, D));
    *tokens = TokenRows(gathered.ids.data(), n, token_length);
  }

  // The codes of n (start, state) rows of row_size floats, each repeated `copies` times in a row.
  GeneratorNetImpl::Code Encode(const float* starts, const float* states, int n, int row_size, int copies) {
    GeneratorNetImpl::Code code = net->Encode(StatePair(Rows(starts, n, row_size), Rows(states, n, row_size)));
    return copies == 1 ? code : code.Repeated(copies);
  }

  // Decodes `copies` descriptions of each row, one position at a time, taking the token that
  // `choose` picks from each row's next-token log-probabilities [rows, V]. The last position can
  // only be EOS, so every description ends.
  Descriptions Unroll(const float* starts, const float* states, int n, int row_size, int copies,
                      const std::function<torch::Tensor(const torch::Tensor&)>& choose) {
    torch::NoGradGuard no_grad;
    const int L = token_length, rows = n * copies;
    Descriptions out{n, copies, L, std::vector<int32_t>(static_cast<size_t>(rows) * L, kPadId),
                     std::vector<int32_t>(rows, 1), std::vector<float>(rows, 0)};
    const GeneratorNetImpl::Code code = Encode(starts, states, n, row_size, copies);
    torch::Tensor hidden = net->InitialState(code);
    torch::Tensor previous = torch::full({rows, 1}, kBosId, torch::kInt64);
    std::vector<bool> done(rows, false);
    for (int r = 0; r < rows; ++r) out.tokens[static_cast<size_t>(r) * L] = kBosId;
    for (int position = 1; position < L; ++position) {
      auto [logits, next_hidden] = net->Decode(previous, code, hidden);
      hidden = next_hidden;
      const torch::Tensor log_probs = NextTokenLogProbs(logits, position, L);
      const torch::Tensor chosen = choose(log_probs);
      const auto chosen_a = chosen.accessor<int64_t, 1>();
      const auto log_a = log_probs.accessor<float, 2>();
      bool all_done = true;
      for (int r = 0; r < rows; ++r) {
        if (done[r]) continue;
        const int token = static_cast<int>(chosen_a[r]);
        out.tokens[static_cast<size_t>(r) * L + position] = token;
        out.counts[r] = position + 1;
        out.log_probs[r] += log_a[r][token];
        done[r] = token == kEosId;
        all_done = all_done && done[r];
      }
      if (all_done) break;
      previous = chosen.unsqueeze(1);
    }
    return out;
  }

  // A loss over rows of several block counts: each count's rows run through the network apart,
  // and their mean losses are weighed by how many rows (or tokens) each has; the rows of one
  // count give their own loss unchanged. `group_loss`: rows of one count -> {mean, weight}, the
  // mean undefined when they train nothing.
  using GroupLoss = std::function<std::pair<torch::Tensor, double>(const std::vector<int>&)>;
  static torch::Tensor Pooled(const std::vector<std::vector<int>>& groups, const GroupLoss& group_loss) {
    if (groups.size() == 1) return group_loss(groups.front()).first;
    torch::Tensor total;
    double weight = 0;
    for (const std::vector<int>& group : groups) {
      const auto [mean, w] = group_loss(group);
      if (!mean.defined() || w == 0) continue;
      total = total.defined() ? total + mean * w : mean * w;
      weight += w;
    }
    return total.defined() ? total / weight : total;
  }
  // The goal decoder's gradients of its loss on colour-augmented rows into its parameters'
  // grads: the mean over the rows that name a goal of their scene of the loss of that goal said
  // either way round. The targets come from the rows as they are (augmentation leaves the block
  // slots, and so the candidates, unchanged). Returns the loss, or nothing when no row names a goal.
  std::optional<float> GoalLossGradients(const PairSet& pairs, const std::vector<int>& rows) {
    const std::vector<std::vector<int>> groups = RowsBySize(pairs, rows);
    // Every count's targets first: each row's gradient is divided by all the trained rows.
    std::vector<std::vector<uint8_t>> targets;
    int trained = 0;
    for (const std::vector<int>& group : groups) {
      int group_trained = 0;
      targets.push_back(GoalTargets(pairs, group, &group_trained));
      trained += group_trained;
    }
    GoalGradients grads{};
    for (int t = 0; t < kNumGoalTensors; ++t) {
      torch::Tensor& parameter = goal_parameters[t];
      if (!parameter.defined()) continue;
      if (!parameter.grad().defined()) parameter.mutable_grad() = torch::zeros_like(parameter);
      grads[t] = parameter.mutable_grad().data_ptr<float>();
      std::fill_n(grads[t], parameter.numel(), 0.0f);
    }
    double loss = 0;
    for (size_t i = 0; i < groups.size(); ++i) {
      // Gathered even when nothing trains, so the augmentation's stream moves as it always did.
      const GatheredRows gathered = GatherRows(pairs, groups[i], true);
      if (trained == 0) continue;
      const int n = static_cast<int>(groups[i].size());
      GoalScoresOf(gathered.starts.data(), gathered.ends.data(), n, pairs.row_size(groups[i].front()));
      loss += GoalLossGradient(goal_forward, targets[i].data(), 1.0f / trained, &goal_d_logits);
      GoalBackward(goal_layout, GoalWeightPointers(), goal_forward, goal_d_logits.data(), &goal_scratch, grads);
    }
    if (trained == 0) return std::nullopt;
    return static_cast<float>(loss / trained);
  }
  // The text decoder's teacher-forced cross-entropy on colour-augmented rows (padding ignored).
  torch::Tensor TextLoss(const PairSet& pairs, const std::vector<int>& rows) {
    return Pooled(RowsBySize(pairs, rows), [&](const std::vector<int>& group) -> std::pair<torch::Tensor, double> {
      torch::Tensor pair, tokens;
      Gather(pairs, group, true, &pair, &tokens);
      const torch::Tensor targets = tokens.narrow(1, 1, token_length - 1);
      const torch::Tensor loss = torch::nn::functional::cross_entropy(
          Logits(pair, tokens).reshape({-1, vocab_size}), targets.reshape({-1}),
          torch::nn::functional::CrossEntropyFuncOptions().ignore_index(kPadId));
      return {loss, targets.ne(kPadId).sum().item<double>()};
    });
  }

  // Teacher forcing: logits for positions 1..L-1 from the tokens before them.
  torch::Tensor Logits(const torch::Tensor& pair, const torch::Tensor& tokens) {
    const GeneratorNetImpl::Code code = net->Encode(pair);
    return net->Decode(tokens.narrow(1, 0, token_length - 1), code, net->InitialState(code)).first;
  }
};

InstructionGenerator::InstructionGenerator(const GeneratorConfig& config, int observation_size, int vocab_size,
                                           int token_length, uint64_t seed)
    : impl_(std::make_unique<Impl>()) {
  // The weights come from torch's global generator, seeded and drawn under its lock.
  const std::lock_guard<std::mutex> lock(TorchGeneratorLock());
  torch::manual_seed(seed);
  Impl& m = *impl_;
  m.config = config;
  m.observation_size = observation_size;
  m.vocab_size = vocab_size;
  m.token_length = token_length;
  m.net = GeneratorNet(config, vocab_size);
  if (m.goal_decoder()) {
    m.goal_layout = GoalLayoutOf(config);
    m.goal_parameters = GoalParameters(*m.net);
  }
  m.augment_rng.seed(seed + 7);
  m.optimizer = std::make_unique<torch::optim::Adam>(m.net->parameters(),
                                                     torch::optim::AdamOptions(config.learning_rate));
}

InstructionGenerator::~InstructionGenerator() = default;

void InstructionGenerator::SetTokenizer(const Tokenizer& tokenizer) {
  Impl& m = *impl_;
  if (m.config.augment_colours) m.colour_tokens = ColourTokenIds(tokenizer);
  if (!m.goal_decoder()) return;
  m.tokenizer = &tokenizer;
  m.readings = std::make_unique<Readings>(tokenizer);
  m.phrasings = std::make_unique<InstructionTable>(tokenizer, PhrasingSplit::kTrain);
}

int64_t InstructionGenerator::steps() const { return impl_->steps; }

float InstructionGenerator::TrainStep(const PairSet& pairs, const std::vector<int>& rows) {
  Impl& m = *impl_;
  if (m.goal_decoder()) {
    const std::optional<float> loss = m.GoalLossGradients(pairs, rows);
    if (!loss) return 0.0f;
    // Adam in one pass per parameter (torch's makes eight operations of each).
    StepAdamInOnePass(*m.optimizer);
    ++m.steps;
    return *loss;
  }
  const torch::Tensor loss = m.TextLoss(pairs, rows);
  if (!loss.defined()) return 0.0f;
  m.optimizer->zero_grad();
  loss.backward();
  m.optimizer->step();
  ++m.steps;
  return loss.item<float>();
}

double InstructionGenerator::TokenAccuracy(const PairSet& pairs, const std::vector<int>& rows) const {
  if (rows.empty()) return 0;
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  // Right and counted rows (goal decoder) or tokens (text decoder), summed over the block counts.
  int64_t right = 0, counted = 0;
  for (const std::vector<int>& group : RowsBySize(pairs, rows)) {
    if (m.goal_decoder()) {
      // The share of rows whose best goal is the row's instruction (said either way round).
      int trained = 0;
      const std::vector<uint8_t> targets = m.GoalTargets(pairs, group, &trained);
      const Impl::GatheredRows gathered = m.GatherRows(pairs, group, false);
      const int n = static_cast<int>(group.size()), row_size = pairs.row_size(group.front());
      const int C = m.Candidates(row_size).size();
      m.GoalScoresOf(gathered.starts.data(), gathered.ends.data(), n, row_size);
      for (int i = 0; i < n; ++i) {
        const float* logits = m.goal_forward.logits.data() + static_cast<size_t>(i) * C;
        const uint8_t* target = targets.data() + static_cast<size_t>(i) * C;
        right += target[std::max_element(logits, logits + C) - logits];  // a row with no target counts 0
      }
      counted += trained;
      continue;
    }
    torch::Tensor pair, tokens;
    m.Gather(pairs, group, false, &pair, &tokens);
    const torch::Tensor predicted = m.Logits(pair, tokens).argmax(2);
    const torch::Tensor targets = tokens.narrow(1, 1, m.token_length - 1);
    const torch::Tensor real = targets != kPadId;
    right += (predicted.eq(targets) & real).sum().item<int64_t>();
    counted += real.sum().item<int64_t>();
  }
  return static_cast<double>(right) / std::max<int64_t>(1, counted);
}

Descriptions InstructionGenerator::Greedy(const float* starts, const float* states, int n, int row_size) const {
  row_size = impl_->RowSize(row_size);
  if (impl_->goal_decoder()) {
    const torch::Tensor log_probs = impl_->GoalLogProbs(starts, states, n, row_size);
    return impl_->WriteGoals(starts, n, row_size, log_probs.argmax(1, true), log_probs);
  }
  return impl_->Unroll(starts, states, n, row_size, 1, [](const torch::Tensor& log_probs) { return log_probs.argmax(1); });
}

Descriptions InstructionGenerator::Beam(const float* starts, const float* states, int n, int width, int keep,
                                        int row_size) const {
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  keep = std::min(keep, width);
  row_size = m.RowSize(row_size);
  if (m.goal_decoder()) {
    // Every goal is one step: the beams are the `keep` best goals.
    const torch::Tensor log_probs = m.GoalLogProbs(starts, states, n, row_size);
    return m.WriteGoals(starts, n, row_size, std::get<1>(log_probs.topk(std::min<int64_t>(keep, log_probs.size(1)), 1)),
                        log_probs);
  }
  const int L = m.token_length, V = m.vocab_size, W = width;
  // Beams of row i are rows i*W .. i*W+W-1; at first only beam 0 is live.
  const GeneratorNetImpl::Code code = m.Encode(starts, states, n, row_size, W);
  torch::Tensor hidden = m.net->InitialState(code);
  torch::Tensor scores = torch::full({n, W}, -INFINITY);
  scores.select(1, 0).fill_(0);
  torch::Tensor history = torch::full({n, W, L}, kPadId, torch::kInt64);
  history.select(2, 0).fill_(kBosId);
  torch::Tensor finished = torch::zeros({n, W}, torch::kBool);
  torch::Tensor previous = torch::full({n * W, 1}, kBosId, torch::kInt64);
  for (int position = 1; position < L; ++position) {
    auto [logits, next_hidden] = m.net->Decode(previous, code, hidden);
    // A finished beam continues only with padding, at no cost.
    torch::Tensor only_padding = torch::full({V}, -INFINITY);
    only_padding[kPadId] = 0;
    const torch::Tensor log_probs = torch::where(finished.unsqueeze(2), only_padding,
                                                 NextTokenLogProbs(logits, position, L).view({n, W, V}));
    const torch::Tensor candidates = (scores.unsqueeze(2) + log_probs).view({n, W * V});
    auto [top_scores, top_index] = candidates.topk(W, 1);
    const torch::Tensor beam = top_index.div(V, "floor");
    const torch::Tensor token = top_index.remainder(V);
    // Reorder beams and their histories, then extend them.
    history = history.gather(1, beam.unsqueeze(2).expand({n, W, L})).clone();
    history.select(2, position).copy_(token);
    finished = finished.gather(1, beam) | token.eq(kEosId) | token.eq(kPadId);
    scores = top_scores;
    const torch::Tensor flat_beam = (beam + torch::arange(n).unsqueeze(1) * W).view({-1});
    hidden = next_hidden.index_select(1, flat_beam);
    previous = token.reshape({n * W, 1});
    if (finished.all().item<bool>()) break;
  }
  // Beams come out of topk best first.
  Descriptions out{n, keep, L, std::vector<int32_t>(static_cast<size_t>(n) * keep * L), std::vector<int32_t>(n * keep),
                   std::vector<float>(n * keep)};
  const auto history_a = history.accessor<int64_t, 3>();
  const auto score_a = scores.accessor<float, 2>();
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < keep; ++k) {
      int count = 0;
      for (int p = 0; p < L; ++p) {
        const int id = static_cast<int>(history_a[i][k][p]);
        out.tokens[(static_cast<size_t>(i) * keep + k) * L + p] = id;
        if (id != kPadId) count = p + 1;
      }
      out.counts[i * keep + k] = count;
      out.log_probs[i * keep + k] = score_a[i][k];
    }
  }
  return out;
}

Descriptions InstructionGenerator::Sample(const float* starts, const float* states, int n, int samples, uint64_t seed,
                                          int row_size) const {
  torch::Generator generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  row_size = impl_->RowSize(row_size);
  if (impl_->goal_decoder()) {
    const torch::Tensor log_probs = impl_->GoalLogProbs(starts, states, n, row_size);
    return impl_->WriteGoals(starts, n, row_size, torch::multinomial(log_probs.exp(), samples, true, generator),
                             log_probs);
  }
  return impl_->Unroll(starts, states, n, row_size, samples, [&](const torch::Tensor& log_probs) {
    return torch::multinomial(log_probs.exp(), 1, false, generator).squeeze(1);
  });
}

std::string InstructionGenerator::Serialize() const {
  return ArchiveBytes(*impl_->net, *impl_->optimizer, impl_->steps);
}

void InstructionGenerator::Deserialize(const std::string& bytes) {
  impl_->steps = LoadArchive(bytes, "generator network", impl_->net.get(), impl_->optimizer.get());
}

std::string InstructionGenerator::AugmentState() const { return RngState(impl_->augment_rng); }

void InstructionGenerator::SetAugmentState(const std::string& state) {
  if (!SetRngState(state, &impl_->augment_rng)) throw std::runtime_error("generator: bad augmentation random stream");
}

// ---- the checker ----

struct AchievementChecker::Impl {
  int observation_size, token_length;
  CheckerNet net{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer;
  int64_t steps = 0;

  torch::Tensor Logits(const float* starts, const float* states, const int32_t* tokens, int n) {
    return net->forward(StatePair(Rows(starts, n, observation_size), Rows(states, n, observation_size)),
                        TokenRows(tokens, n, token_length));
  }
};

AchievementChecker::AchievementChecker(const GeneratorConfig& config, int observation_size, int vocab_size,
                                       int token_length, uint64_t seed)
    : impl_(std::make_unique<Impl>()) {
  // The weights come from torch's global generator, seeded and drawn under its lock.
  const std::lock_guard<std::mutex> lock(TorchGeneratorLock());
  torch::manual_seed(seed + 1);
  Impl& m = *impl_;
  m.observation_size = observation_size;
  m.token_length = token_length;
  m.net = CheckerNet(config, observation_size, vocab_size, token_length);
  m.optimizer = std::make_unique<torch::optim::Adam>(m.net->parameters(),
                                                     torch::optim::AdamOptions(config.learning_rate));
}

AchievementChecker::~AchievementChecker() = default;

float AchievementChecker::TrainStep(const float* starts, const float* states, const int32_t* tokens,
                                    const float* labels, int n) {
  Impl& m = *impl_;
  const torch::Tensor loss = torch::binary_cross_entropy_with_logits(m.Logits(starts, states, tokens, n),
                                                                     Rows(labels, n, 1).squeeze(1));
  m.optimizer->zero_grad();
  loss.backward();
  m.optimizer->step();
  ++m.steps;
  return loss.item<float>();
}

void AchievementChecker::Probabilities(const float* starts, const float* states, const int32_t* tokens, int n,
                                       float* out) const {
  if (n == 0) return;
  torch::NoGradGuard no_grad;
  const torch::Tensor p = torch::sigmoid(impl_->Logits(starts, states, tokens, n)).contiguous();
  std::copy_n(p.data_ptr<float>(), n, out);
}

std::string AchievementChecker::Serialize() const {
  return ArchiveBytes(*impl_->net, *impl_->optimizer, impl_->steps);
}

void AchievementChecker::Deserialize(const std::string& bytes) {
  impl_->steps = LoadArchive(bytes, "achievement checker", impl_->net.get(), impl_->optimizer.get());
}

}  // namespace higher
