#include "instruction_gen/models.h"

#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <functional>
#include <numeric>
#include <random>
#include <sstream>

#include "envs/goal.h"
#include "tokenizer/tokenizer.h"

namespace higher {

void PairSet::Add(const float* start, const float* end, const int32_t* ids, int count, int kind) {
  starts.insert(starts.end(), start, start + observation_size);
  ends.insert(ends.end(), end, end + observation_size);
  tokens.insert(tokens.end(), ids, ids + token_length);
  counts.push_back(count);
  kinds.push_back(static_cast<int8_t>(kind));
}

void PairSet::EraseFront(int n) {
  n = std::min(n, size());
  starts.erase(starts.begin(), starts.begin() + static_cast<size_t>(n) * observation_size);
  ends.erase(ends.begin(), ends.begin() + static_cast<size_t>(n) * observation_size);
  tokens.erase(tokens.begin(), tokens.begin() + static_cast<size_t>(n) * token_length);
  counts.erase(counts.begin(), counts.begin() + n);
  kinds.erase(kinds.begin(), kinds.begin() + n);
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

// Encoder MLP over the state pair -> the GRU decoder's first hidden state; beside it, a shared
// MLP encodes each block (its start and end position, its move, its colour) and the decoder
// attends over those block codes at every step, so naming a block's colour and then its place
// reads one block instead of untangling slots from a flat vector. With pair_codes, a second
// MLP encodes each ordered pair of blocks (where one is relative to the other at the start and
// now, and both colours), and the decoder attends over those pair codes apart: in one
// attention with the block codes they took precision on the random pairs from 0.73 to 0.28.
class GeneratorNetImpl : public torch::nn::Module {
 public:
  GeneratorNetImpl(const GeneratorConfig& c, int observation_size, int vocab_size)
      : num_blocks_((observation_size - 2) / kFloatsPerBlock) {
    encoder2_ = register_module("encoder2", torch::nn::Linear(c.hidden, c.hidden));
    block1_ = register_module("block1", torch::nn::Linear(3 * kFloatsPerBlock, c.hidden));
    block2_ = register_module("block2", torch::nn::Linear(c.hidden, c.hidden));
    embedding_ = register_module("embedding", torch::nn::Embedding(vocab_size, c.embedding_dim));
    gru_ = register_module(
        "gru", torch::nn::GRU(torch::nn::GRUOptions(c.embedding_dim + c.hidden, c.hidden).batch_first(true)));
    output_ = register_module("output", torch::nn::Linear((c.pair_codes ? 3 : 2) * c.hidden, vocab_size));
    if (c.pair_codes) {
      std::vector<int64_t> first, second;
      for (int i = 0; i < num_blocks_; ++i) {
        for (int j = 0; j < num_blocks_; ++j) {
          if (i != j) first.push_back(i), second.push_back(j);
        }
      }
      pair_first_ = torch::tensor(first, torch::kInt64);
      pair_second_ = torch::tensor(second, torch::kInt64);
      pair1_ = register_module("pair1", torch::nn::Linear(4 + 2 * kNumColors, c.hidden));
      pair2_ = register_module("pair2", torch::nn::Linear(c.hidden, c.hidden));
    }
  }

  struct Code {
    torch::Tensor pair;    // [B, H], also the first hidden state
    torch::Tensor blocks;  // [B, n, H]
    torch::Tensor pairs;   // [B, n(n-1), H] with pair_codes, else undefined
  };
  // [B, 3D] (start, state, change) -> codes.
  Code Encode(const torch::Tensor& pair) {
    const int64_t batch = pair.size(0), D = pair.size(1) / 3;
    // Each block's floats in the three parts, side by side: [B, n, 3 * kFloatsPerBlock].
    std::vector<torch::Tensor> parts;
    for (int part = 0; part < 3; ++part) {
      parts.push_back(pair.narrow(1, part * D, num_blocks_ * kFloatsPerBlock).view({batch, num_blocks_, kFloatsPerBlock}));
    }
    Code code;
    code.blocks = torch::relu(block2_->forward(torch::relu(block1_->forward(torch::cat(parts, 2)))));
    if (pair1_) {
      // Offsets between the two blocks at the start and now, at the scale kPairOffsetScale.
      auto offset = [&](const torch::Tensor& part) {
        const torch::Tensor positions = part.narrow(2, 0, 2);
        return (positions.index_select(1, pair_first_) - positions.index_select(1, pair_second_)) *
               (kPairOffsetScale / kPositionScale);
      };
      const torch::Tensor colours = parts[1].narrow(2, 2, kNumColors);
      const torch::Tensor input = torch::cat(
          {offset(parts[0]), offset(parts[1]), colours.index_select(1, pair_first_), colours.index_select(1, pair_second_)}, 2);
      code.pairs = torch::relu(pair2_->forward(torch::relu(pair1_->forward(input))));
    }
    // The pair code pools the block codes: the same for any order of the block slots.
    code.pair = torch::tanh(encoder2_->forward(std::get<0>(code.blocks.max(1))));
    return code;
  }
  // Tokens [B, T] with codes and hidden [1, B, H] -> logits [B, T, V], new hidden.
  std::pair<torch::Tensor, torch::Tensor> Decode(const torch::Tensor& tokens, const Code& code,
                                                 const torch::Tensor& hidden) {
    const torch::Tensor context = code.pair.unsqueeze(1).expand({-1, tokens.size(1), -1});
    auto [outputs, next] = gru_->forward(torch::cat({embedding_->forward(tokens), context}, 2), hidden);
    // Dot-product attention of each step's output over the block codes (and the pair codes).
    auto attend = [&](const torch::Tensor& codes) {
      return torch::bmm(torch::softmax(torch::bmm(outputs, codes.transpose(1, 2)), 2), codes);
    };
    std::vector<torch::Tensor> features = {outputs, attend(code.blocks)};
    if (code.pairs.defined()) features.push_back(attend(code.pairs));
    return {output_->forward(torch::cat(features, 2)), next};
  }

 private:
  // Pair offsets at the block inputs' scale (metres x 4). Scaled x 10 in one attention with the
  // block codes, region precision on the random pairs fell further (0.17 against 0.28 at x 4).
  static constexpr float kPairOffsetScale = 4.0f;
  int num_blocks_;
  torch::nn::Linear encoder2_{nullptr}, block1_{nullptr}, block2_{nullptr}, output_{nullptr};
  torch::nn::Linear pair1_{nullptr}, pair2_{nullptr};
  torch::Tensor pair_first_, pair_second_;  // block indices of each ordered pair
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::GRU gru_{nullptr};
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

// ---- the generator ----

struct InstructionGenerator::Impl {
  GeneratorConfig config;
  int observation_size, vocab_size, token_length;
  GeneratorNet net{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer;
  int64_t steps = 0;

  std::vector<int32_t> colour_tokens;  // empty: no colour augmentation
  std::mt19937_64 augment_rng;

  // Pair rows as tensors: state pairs [n, 3D] and tokens [n, L]; `augment` permutes colours.
  void Gather(const PairSet& pairs, const std::vector<int>& rows, bool augment, torch::Tensor* pair,
              torch::Tensor* tokens) {
    const int n = static_cast<int>(rows.size());
    std::vector<float> starts(static_cast<size_t>(n) * observation_size), ends(starts.size());
    std::vector<int32_t> ids(static_cast<size_t>(n) * token_length);
    const int num_blocks = (observation_size - 2) / kFloatsPerBlock;
    std::array<int, kNumColors> permutation;
    for (int i = 0; i < n; ++i) {
      float* start = starts.data() + static_cast<size_t>(i) * observation_size;
      float* end = ends.data() + static_cast<size_t>(i) * observation_size;
      int32_t* row_ids = ids.data() + static_cast<size_t>(i) * token_length;
      std::copy_n(pairs.start(rows[i]), observation_size, start);
      std::copy_n(pairs.end(rows[i]), observation_size, end);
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
    *pair = StatePair(Rows(starts.data(), n, observation_size), Rows(ends.data(), n, observation_size));
    *tokens = TokenRows(ids.data(), n, token_length);
  }

  // The codes of n (start, state) rows, each repeated `copies` times in a row.
  GeneratorNetImpl::Code Encode(const float* starts, const float* states, int n, int copies) {
    GeneratorNetImpl::Code code = net->Encode(StatePair(Rows(starts, n, observation_size), Rows(states, n, observation_size)));
    if (copies == 1) return code;
    code.pair = code.pair.repeat_interleave(copies, 0);
    code.blocks = code.blocks.repeat_interleave(copies, 0);
    if (code.pairs.defined()) code.pairs = code.pairs.repeat_interleave(copies, 0);
    return code;
  }

  // Decodes `copies` descriptions of each row, one position at a time, taking the token that
  // `choose` picks from each row's next-token log-probabilities [rows, V]. The last position can
  // only be EOS, so every description ends.
  Descriptions Unroll(const float* starts, const float* states, int n, int copies,
                      const std::function<torch::Tensor(const torch::Tensor&)>& choose) {
    torch::NoGradGuard no_grad;
    const int L = token_length, rows = n * copies;
    Descriptions out{n, copies, L, std::vector<int32_t>(static_cast<size_t>(rows) * L, kPadId),
                     std::vector<int32_t>(rows, 1), std::vector<float>(rows, 0)};
    const GeneratorNetImpl::Code code = Encode(starts, states, n, copies);
    torch::Tensor hidden = code.pair.unsqueeze(0);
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

  // Teacher forcing: logits for positions 1..L-1 from the tokens before them.
  torch::Tensor Logits(const torch::Tensor& pair, const torch::Tensor& tokens) {
    const GeneratorNetImpl::Code code = net->Encode(pair);
    return net->Decode(tokens.narrow(1, 0, token_length - 1), code, code.pair.unsqueeze(0)).first;
  }
};

InstructionGenerator::InstructionGenerator(const GeneratorConfig& config, int observation_size, int vocab_size,
                                           int token_length, uint64_t seed)
    : impl_(std::make_unique<Impl>()) {
  torch::manual_seed(seed);
  Impl& m = *impl_;
  m.config = config;
  m.observation_size = observation_size;
  m.vocab_size = vocab_size;
  m.token_length = token_length;
  m.net = GeneratorNet(config, observation_size, vocab_size);
  m.augment_rng.seed(seed + 7);
  m.optimizer = std::make_unique<torch::optim::Adam>(m.net->parameters(),
                                                     torch::optim::AdamOptions(config.learning_rate));
}

InstructionGenerator::~InstructionGenerator() = default;

void InstructionGenerator::SetColourTokens(const std::vector<int32_t>& ids) { impl_->colour_tokens = ids; }

int64_t InstructionGenerator::steps() const { return impl_->steps; }

float InstructionGenerator::TrainStep(const PairSet& pairs, const std::vector<int>& rows) {
  Impl& m = *impl_;
  torch::Tensor pair, tokens;
  m.Gather(pairs, rows, true, &pair, &tokens);
  const torch::Tensor logits = m.Logits(pair, tokens);
  const torch::Tensor targets = tokens.narrow(1, 1, m.token_length - 1);
  const torch::Tensor loss = torch::nn::functional::cross_entropy(
      logits.reshape({-1, m.vocab_size}), targets.reshape({-1}),
      torch::nn::functional::CrossEntropyFuncOptions().ignore_index(kPadId));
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
  torch::Tensor pair, tokens;
  m.Gather(pairs, rows, false, &pair, &tokens);
  const torch::Tensor predicted = m.Logits(pair, tokens).argmax(2);
  const torch::Tensor targets = tokens.narrow(1, 1, m.token_length - 1);
  const torch::Tensor real = targets != kPadId;
  return (predicted.eq(targets) & real).sum().item<double>() / std::max<int64_t>(1, real.sum().item<int64_t>());
}

Descriptions InstructionGenerator::Greedy(const float* starts, const float* states, int n) const {
  return impl_->Unroll(starts, states, n, 1, [](const torch::Tensor& log_probs) { return log_probs.argmax(1); });
}

Descriptions InstructionGenerator::Beam(const float* starts, const float* states, int n, int width, int keep) const {
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  const int L = m.token_length, V = m.vocab_size, W = width;
  keep = std::min(keep, width);
  // Beams of row i are rows i*W .. i*W+W-1; at first only beam 0 is live.
  const GeneratorNetImpl::Code code = m.Encode(starts, states, n, W);
  torch::Tensor hidden = code.pair.unsqueeze(0);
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

Descriptions InstructionGenerator::Sample(const float* starts, const float* states, int n, int samples,
                                          uint64_t seed) const {
  torch::Generator generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  return impl_->Unroll(starts, states, n, samples, [&](const torch::Tensor& log_probs) {
    return torch::multinomial(log_probs.exp(), 1, false, generator).squeeze(1);
  });
}

std::string InstructionGenerator::Serialize() const {
  return ArchiveBytes(*impl_->net, *impl_->optimizer, impl_->steps);
}

void InstructionGenerator::Deserialize(const std::string& bytes) {
  impl_->steps = LoadArchive(bytes, "generator network", impl_->net.get(), impl_->optimizer.get());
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
