#include "instruction_gen/models.h"

#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <functional>
#include <mutex>
#include <numeric>
#include <random>
#include <sstream>

#include "agent/readings.h"
#include "agent/relabel.h"
#include "base/random_state.h"
#include "envs/goal.h"
#include "envs/language.h"
#include "instruction_gen/linear_beside_shared.h"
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

// Positions are metres within +-0.4 while colours are one-hot: positions scaled to about +-1.6.
constexpr float kPositionScale = 4.0f;

// What the encoders read: both states and what changed between them.
torch::Tensor StatePair(const torch::Tensor& starts, const torch::Tensor& states) {
  const torch::Tensor scale = torch::tensor(ObservationScale(static_cast<int>(starts.size(1)), kPositionScale));
  const torch::Tensor a = starts * scale, b = states * scale;
  return torch::cat({a, b, b - a}, 1);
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

// A shared MLP encodes each block (its start and end position, its move, its colour), and their
// max-pool codes the scene; with pair codes (pair_codes, or the goal decoder) a second MLP
// encodes each ordered pair of blocks (where one is from the other at the start and now, and
// both colours). The goal decoder scores every goal from those codes (GoalLogits); the text
// decoder is a GRU that starts from the scene's code and attends, at every step, over the block
// codes and apart over the pair codes, so naming a block's colour and then its place reads one
// block instead of untangling slots from a flat vector. No weight depends on the block count:
// a forward reads its rows' count from their width (the rows of one count at a time).
class GeneratorNetImpl : public torch::nn::Module {
 public:
  GeneratorNetImpl(const GeneratorConfig& c, int vocab_size) {
    encoder2_ = register_module("encoder2", torch::nn::Linear(c.hidden, c.hidden));
    block1_ = register_module("block1", torch::nn::Linear(3 * kFloatsPerBlock, c.hidden));
    block2_ = register_module("block2", torch::nn::Linear(c.hidden, c.hidden));
    if (c.decoder != "goal") embedding_ = register_module("embedding", torch::nn::Embedding(vocab_size, c.embedding_dim));
    hidden_ = c.hidden;
    const bool pairs = c.pair_codes || c.decoder == "goal";
    attended_ = (pairs ? 2 : 1) * c.hidden;
    if (c.decoder == "goal") {
      relation_head1_ = register_module("relation_head1", torch::nn::Linear(2 * c.hidden, c.hidden));
      relation_head2_ = register_module("relation_head2", torch::nn::Linear(c.hidden, kScoresPerPair));
      region_head1_ = register_module("region_head1", torch::nn::Linear(2 * c.hidden, c.hidden));
      region_head2_ = register_module("region_head2", torch::nn::Linear(c.hidden, kNumRegions));
      if (c.describe_nothing) nothing_head_ = register_module("nothing_head", torch::nn::Linear(c.hidden, 1));
    } else if (c.input_feeding) {
      cell_ = register_module("cell", torch::nn::GRUCell(torch::nn::GRUCellOptions(
                                          c.embedding_dim + c.hidden + attended_, c.hidden)));
    } else {
      gru_ = register_module(
          "gru", torch::nn::GRU(torch::nn::GRUOptions(c.embedding_dim + c.hidden, c.hidden).batch_first(true)));
    }
    if (c.decoder != "goal") output_ = register_module("output", torch::nn::Linear(c.hidden + attended_, vocab_size));
    if (pairs) {
      for (int n = 2; n <= kMaxBlocks; ++n) {
        std::vector<int64_t> first, second;
        for (int i = 0; i < n; ++i) {
          for (int j = 0; j < n; ++j) {
            if (i != j) first.push_back(i), second.push_back(j);
          }
        }
        pair_first_[n] = torch::tensor(first, torch::kInt64);
        pair_second_[n] = torch::tensor(second, torch::kInt64);
      }
      pair_geometry_ = c.pair_geometry;
      const int per_state = pair_geometry_ ? kPairGeometry : 2;
      pair1_ = register_module("pair1", torch::nn::Linear(2 * per_state + 2 * kNumColors, c.hidden));
      pair2_ = register_module("pair2", torch::nn::Linear(c.hidden, c.hidden));
      if (c.colour_keys && c.decoder != "goal") pair_key_ = register_module("pair_key", torch::nn::Linear(2 * kNumColors, c.hidden));
    }
    if (c.colour_keys && c.decoder != "goal") block_key_ = register_module("block_key", torch::nn::Linear(kNumColors, c.hidden));
  }

  struct Code {
    torch::Tensor pair;    // [B, H], also the first hidden state
    torch::Tensor blocks;  // [B, n, H]
    torch::Tensor pairs;   // [B, n(n-1), H] with pair_codes, else undefined
    // What the attention matches its query against: the codes, plus with colour_keys a
    // projection of the colours (each block's; each pair's first and second).
    torch::Tensor block_keys, pair_keys;
    Code Repeated(int copies) const {
      auto repeat = [&](const torch::Tensor& t) { return t.defined() ? t.repeat_interleave(copies, 0) : t; };
      return {repeat(pair), repeat(blocks), repeat(pairs), repeat(block_keys), repeat(pair_keys)};
    }
  };
  // [B, 3D] (start, state, change) of rows of one block count -> codes.
  Code Encode(const torch::Tensor& pair) {
    const int64_t batch = pair.size(0), D = pair.size(1) / 3;
    const int n = BlockCountOf(static_cast<int>(D));
    // Each block's floats in the three parts, side by side: [B, n, 3 * kFloatsPerBlock].
    std::vector<torch::Tensor> parts;
    for (int part = 0; part < 3; ++part) {
      parts.push_back(pair.narrow(1, part * D, n * kFloatsPerBlock).view({batch, n, kFloatsPerBlock}));
    }
    Code code;
    code.blocks = torch::relu(block2_->forward(torch::relu(block1_->forward(torch::cat(parts, 2)))));
    const torch::Tensor colours = parts[1].narrow(2, 2, kNumColors);
    code.block_keys = block_key_ ? code.blocks + block_key_->forward(colours) : code.blocks;
    if (pair1_) {
      // Where the first block is from the second, at the start and now: the offset, its length
      // and its direction. Relations are a cone around a direction within a distance, so with
      // the length and direction as inputs each limit is one threshold of one input.
      auto geometry = [&](const torch::Tensor& part) {
        const torch::Tensor positions = part.narrow(2, 0, 2);
        const torch::Tensor offset = positions.index_select(1, pair_first_[n]) - positions.index_select(1, pair_second_[n]);
        if (!pair_geometry_) return offset;
        const torch::Tensor length = offset.norm(2, 2, true);
        return torch::cat({offset, length, offset / length.clamp_min(kMinPairDistance)}, 2);
      };
      const torch::Tensor pair_colours =
          torch::cat({colours.index_select(1, pair_first_[n]), colours.index_select(1, pair_second_[n])}, 2);
      const torch::Tensor input = torch::cat({geometry(parts[0]), geometry(parts[1]), pair_colours}, 2);
      code.pairs = torch::relu(pair2_->forward(torch::relu(pair1_->forward(input))));
      code.pair_keys = pair_key_ ? code.pairs + pair_key_->forward(pair_colours) : code.pairs;
    }
    // The pair code pools the block codes: the same for any order of the block slots.
    code.pair = torch::tanh(encoder2_->forward(std::get<0>(code.blocks.max(1))));
    return code;
  }
  // The goal decoder's scores [B, candidates]: per ordered pair of blocks (first, second), one per
  // relation of the first to the second, then "near"; then per block one per region; with
  // describe_nothing, last, "nothing was achieved". Each reads its pair's or block's code beside
  // the pooled code of the whole scene (the last one that code alone).
  torch::Tensor GoalLogits(const Code& code) {
    auto head = [&](const torch::Tensor& codes, torch::nn::Linear& first, torch::nn::Linear& second) {
      return second->forward(torch::relu(LinearBesideShared(first, codes, code.pair))).flatten(1);
    };
    std::vector<torch::Tensor> scores = {head(code.pairs, relation_head1_, relation_head2_),
                                         head(code.blocks, region_head1_, region_head2_)};
    if (nothing_head_) scores.push_back(nothing_head_->forward(code.pair));
    return torch::cat(scores, 1);
  }
  // The goal decoder's candidates per pair: a relation each, then "near".
  static constexpr int kScoresPerPair = kNumRelations + 1;

  // The decoder's state before the first token, [1, B, S]: the GRU's hidden state (the pooled
  // code) and, with input feeding, the attended codes of the step before (zeros at first).
  torch::Tensor InitialState(const Code& code) const {
    if (!cell_) return code.pair.unsqueeze(0);
    return torch::cat({code.pair, torch::zeros({code.pair.size(0), attended_})}, 1).unsqueeze(0);
  }
  // Tokens [B, T] with codes and a state [1, B, S] -> logits [B, T, V], the state after them.
  std::pair<torch::Tensor, torch::Tensor> Decode(const torch::Tensor& tokens, const Code& code,
                                                 const torch::Tensor& state) {
    const torch::Tensor embedded = embedding_->forward(tokens);
    if (!cell_) {
      const torch::Tensor context = code.pair.unsqueeze(1).expand({-1, tokens.size(1), -1});
      auto [outputs, next] = gru_->forward(torch::cat({embedded, context}, 2), state);
      return {output_->forward(torch::cat({outputs, Attend(outputs, code)}, 2)), next};
    }
    // Input feeding: each step reads what the step before attended to, so the block or pair
    // it named a colour from is the one it goes on to name a direction, region and reference
    // from (without it, most wrong relations had the right blocks in the wrong direction).
    torch::Tensor hidden = state[0].narrow(1, 0, hidden_), attended = state[0].narrow(1, hidden_, attended_);
    std::vector<torch::Tensor> logits;
    for (int64_t t = 0; t < tokens.size(1); ++t) {
      hidden = cell_->forward(torch::cat({embedded.select(1, t), code.pair, attended}, 1), hidden);
      attended = Attend(hidden.unsqueeze(1), code).squeeze(1);
      logits.push_back(output_->forward(torch::cat({hidden, attended}, 1)));
    }
    return {torch::stack(logits, 1), torch::cat({hidden, attended}, 1).unsqueeze(0)};
  }

 private:
  // Dot-product attention of decoder outputs [B, T, H] over the block codes, and apart over the
  // pair codes when there are some: [B, T, attended_].
  torch::Tensor Attend(const torch::Tensor& outputs, const Code& code) const {
    auto attend = [&](const torch::Tensor& keys, const torch::Tensor& codes) {
      return torch::bmm(torch::softmax(torch::bmm(outputs, keys.transpose(1, 2)), 2), codes);
    };
    if (!code.pairs.defined()) return attend(code.block_keys, code.blocks);
    return torch::cat({attend(code.block_keys, code.blocks), attend(code.pair_keys, code.pairs)}, 2);
  }

  // Pair inputs per state: offset (2), its length, its direction (2); at the block inputs'
  // scale (metres x kPositionScale).
  static constexpr int kPairGeometry = 5;
  // Below this (scaled) length a direction is noise; blocks are never this close (5 cm cubes).
  static constexpr float kMinPairDistance = 1e-3f;
  int hidden_ = 0, attended_ = 0;  // GRU width; width of the attended codes
  bool pair_geometry_ = false;
  torch::nn::Linear encoder2_{nullptr}, block1_{nullptr}, block2_{nullptr}, output_{nullptr};
  torch::nn::Linear pair1_{nullptr}, pair2_{nullptr};
  torch::nn::Linear block_key_{nullptr}, pair_key_{nullptr};  // with colour_keys
  torch::nn::Linear relation_head1_{nullptr}, relation_head2_{nullptr}, region_head1_{nullptr}, region_head2_{nullptr};
  torch::nn::Linear nothing_head_{nullptr};  // describe_nothing
  // Per block count, the block indices of each ordered pair.
  std::array<torch::Tensor, kMaxBlocks + 1> pair_first_, pair_second_;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::GRU gru_{nullptr};       // without input feeding: the whole sequence in one call
  torch::nn::GRUCell cell_{nullptr};  // with it: one step at a time
};
TORCH_MODULE(GeneratorNet);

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
  int goals() const { return pairs() * GeneratorNetImpl::kScoresPerPair + blocks * kNumRegions; }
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
    const int pair_scores = pairs() * GeneratorNetImpl::kScoresPerPair;
    if (candidate >= pair_scores) {
      const int block = (candidate - pair_scores) / kNumRegions;
      return Goal::MakeRegion(colours[block], static_cast<Region>((candidate - pair_scores) % kNumRegions));
    }
    const auto [first, second] = PairBlocks(candidate / GeneratorNetImpl::kScoresPerPair);
    const int score = candidate % GeneratorNetImpl::kScoresPerPair;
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
      return {pairs() * GeneratorNetImpl::kScoresPerPair + s * kNumRegions + static_cast<int>(goal.region)};
    }
    if (r >= blocks || r == s) return {};
    const int own = PairIndex(s, r) * GeneratorNetImpl::kScoresPerPair +
                    (goal.kind == GoalKind::kNear ? kNumRelations : static_cast<int>(goal.relation));
    return {own, Reverse(own)};
  }
  // The candidate that says the same fact the other way round: "A left of B" for "B right of
  // A", "B near A" for "A near B"; a region candidate itself.
  int Reverse(int candidate) const {
    const int k = GeneratorNetImpl::kScoresPerPair, score = candidate % k;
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

  bool goal_decoder() const { return config.decoder == "goal"; }
  // Rows of row_size floats, 0 standing for the generator's own observation size.
  int RowSize(int row_size) const { return row_size > 0 ? row_size : observation_size; }
  // A start state's hash: it picks the phrasings and the ways round of the row's descriptions.
  static uint64_t StartHash(const float* start, int row_size) {
    return std::hash<std::string>{}(std::string(reinterpret_cast<const char*>(start), row_size * sizeof(float)));
  }
  GoalCandidates Candidates(int row_size) const { return {BlockCountOf(row_size), config.describe_nothing}; }
  // [rows, candidates] for rows of one block count: true where a candidate says the row's
  // instruction, or "nothing" for an empty one (none when its text does not parse or names a
  // block the scene lacks, or is empty without describe_nothing: such rows do not train the goal
  // decoder).
  torch::Tensor GoalTargets(const PairSet& pairs, const std::vector<int>& rows) const {
    if (tokenizer == nullptr) throw std::logic_error("the goal decoder needs SetTokenizer");
    const GoalCandidates candidates = Candidates(pairs.row_size(rows.front()));
    torch::Tensor targets = torch::zeros({static_cast<int64_t>(rows.size()), candidates.size()}, torch::kBool);
    auto a = targets.accessor<bool, 2>();
    for (size_t i = 0; i < rows.size(); ++i) {
      const Reading& reading = readings->Read(pairs.ids(rows[i]), pairs.counts[rows[i]]);
      if (reading.text.empty() && config.describe_nothing) a[i][candidates.goals()] = true;
      const ParseResult& parsed = reading.parsed;
      if (!parsed.ok) continue;
      for (int c : candidates.CandidatesOf(parsed.goal, candidates.SlotColours(pairs.start(rows[i])))) a[i][c] = true;
    }
    return targets;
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
    const torch::Tensor views = torch::log_softmax(net->GoalLogits(Encode(starts, states, n, row_size, 1)), 1);
    const GoalCandidates candidates = Candidates(row_size);
    const int C = candidates.size();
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

  // Pair rows of one block count as tensors: state pairs [n, 3D] and tokens [n, L]; `augment`
  // permutes colours.
  void Gather(const PairSet& pairs, const std::vector<int>& rows, bool augment, torch::Tensor* pair,
              torch::Tensor* tokens) {
    const int n = static_cast<int>(rows.size()), D = pairs.row_size(rows.front());
    std::vector<float> starts(static_cast<size_t>(n) * D), ends(starts.size());
    std::vector<int32_t> ids(static_cast<size_t>(n) * token_length);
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
    *pair = StatePair(Rows(starts.data(), n, D), Rows(ends.data(), n, D));
    *tokens = TokenRows(ids.data(), n, token_length);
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
  // The goal decoder's loss on colour-augmented rows: that of each row's goal said either way
  // round. The targets come from the rows as they are (augmentation leaves the block slots, and
  // so the candidates, unchanged). Undefined when no row names a goal of its scene.
  torch::Tensor GoalLoss(const PairSet& pairs, const std::vector<int>& rows) {
    return Pooled(RowsBySize(pairs, rows), [&](const std::vector<int>& group) -> std::pair<torch::Tensor, double> {
      torch::Tensor pair, tokens;
      const torch::Tensor targets = GoalTargets(pairs, group);
      Gather(pairs, group, true, &pair, &tokens);
      const torch::Tensor logits = net->GoalLogits(net->Encode(pair));
      const torch::Tensor said = torch::logsumexp(logits.masked_fill(targets.logical_not(), -INFINITY), 1);
      const torch::Tensor trained = targets.any(1);
      const int64_t trained_rows = trained.sum().item<int64_t>();
      if (trained_rows == 0) return {};
      return {(torch::logsumexp(logits, 1) - said).masked_select(trained).mean(), static_cast<double>(trained_rows)};
    });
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
  const torch::Tensor loss = m.goal_decoder() ? m.GoalLoss(pairs, rows) : m.TextLoss(pairs, rows);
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
    torch::Tensor pair, tokens;
    if (m.goal_decoder()) {
      // The share of rows whose best goal is the row's instruction (said either way round).
      const torch::Tensor targets = m.GoalTargets(pairs, group);
      m.Gather(pairs, group, false, &pair, &tokens);
      const torch::Tensor best = m.net->GoalLogits(m.net->Encode(pair)).argmax(1, true);
      const torch::Tensor trained = targets.any(1);
      right += (targets.gather(1, best).squeeze(1) & trained).sum().item<int64_t>();
      counted += trained.sum().item<int64_t>();
      continue;
    }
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
