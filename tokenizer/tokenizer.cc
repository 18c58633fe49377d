#include "tokenizer/tokenizer.h"

#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>

#include <fstream>
#include <set>
#include <sstream>
#include <unordered_map>

#include "envs/file_util.h"
#include "envs/json_fields.h"
#include "envs/language.h"
#include "envs/oracle.h"

namespace higher {
namespace {

// Feeds the trainer from memory.
class VectorIterator : public sentencepiece::SentenceIterator {
 public:
  explicit VectorIterator(const std::vector<std::string>& sentences) : sentences_(sentences) {}
  bool done() const override { return index_ >= sentences_.size(); }
  void Next() override { ++index_; }
  const std::string& value() const override { return sentences_[index_]; }
  sentencepiece::util::Status status() const override { return {}; }

 private:
  const std::vector<std::string>& sentences_;
  size_t index_ = 0;
};

}  // namespace

TokenizerConfig TokenizerConfigFromJson(const nlohmann::json& json, const std::string& where) {
  TokenizerConfig config;
  JsonFields fields(json, where);
  fields.Read("vocab_size", &config.vocab_size);
  fields.Read("model_type", &config.model_type);
  fields.Read("max_length", &config.max_length);
  fields.RejectUnknownKeys();
  Require(config.vocab_size >= 8 && config.vocab_size <= 100000, fields.Name("vocab_size"),
          "expected 8 to 100000");
  static const std::set<std::string> kTypes = {"unigram", "bpe", "word", "char"};
  Require(kTypes.count(config.model_type) == 1, fields.Name("model_type"),
          "expected unigram, bpe, word or char, got \"" + config.model_type + "\"");
  Require(config.max_length >= 3 && config.max_length <= 512, fields.Name("max_length"),
          "expected 3 to 512");
  return config;
}

nlohmann::json TokenizerConfigToJson(const TokenizerConfig& config) {
  return {{"vocab_size", config.vocab_size},
          {"model_type", config.model_type},
          {"max_length", config.max_length}};
}

Tokenizer::Tokenizer(std::string bytes, int max_length)
    : bytes_(std::move(bytes)),
      max_length_(max_length),
      processor_(std::make_unique<sentencepiece::SentencePieceProcessor>()) {
  if (max_length_ < 3) throw TokenizerError("tokenizer: max_length must be at least 3");
  const auto status = processor_->LoadFromSerializedProto(bytes_);
  if (!status.ok()) throw TokenizerError("tokenizer: not a SentencePiece model: " + status.ToString());
  // The ids the rest of the project relies on.
  if (processor_->pad_id() != kPadId || processor_->unk_id() != kUnkId ||
      processor_->bos_id() != kBosId || processor_->eos_id() != kEosId) {
    throw TokenizerError("tokenizer: the model's special ids are not pad 0, unk 1, bos 2, eos 3");
  }
}

Tokenizer::Tokenizer(Tokenizer&&) noexcept = default;
Tokenizer& Tokenizer::operator=(Tokenizer&&) noexcept = default;
Tokenizer::~Tokenizer() = default;

Tokenizer Tokenizer::Train(const std::vector<std::string>& sentences, const TokenizerConfig& config) {
  if (sentences.empty()) throw TokenizerError("tokenizer: no sentences to train on");
  std::vector<std::string> normalized;
  normalized.reserve(sentences.size());
  for (const std::string& sentence : sentences) normalized.push_back(NormalizeText(sentence));

  // In memory, single-threaded (so training is deterministic), quiet, with fixed special ids;
  // vocab_size is an upper bound for a small corpus (hard_vocab_limit off).
  const std::unordered_map<std::string, std::string> options = {
      {"model_type", config.model_type},
      {"vocab_size", std::to_string(config.vocab_size)},
      {"hard_vocab_limit", "false"},
      {"character_coverage", "1.0"},
      // Text arrives normalised (NormalizeText): no Unicode rules, which also keeps the model
      // small (the default NFKC table alone is ~240 kB).
      {"normalization_rule_name", "identity"},
      {"pad_id", std::to_string(kPadId)},
      {"unk_id", std::to_string(kUnkId)},
      {"bos_id", std::to_string(kBosId)},
      {"eos_id", std::to_string(kEosId)},
      {"num_threads", "1"},
      {"minloglevel", "2"},
  };
  VectorIterator iterator(normalized);
  std::string bytes;
  const auto status = sentencepiece::SentencePieceTrainer::Train(options, &iterator, &bytes);
  if (!status.ok()) throw TokenizerError("tokenizer: training failed: " + status.ToString());
  return Tokenizer(std::move(bytes), config.max_length);
}

Tokenizer Tokenizer::FromBytes(const std::string& bytes, int max_length) {
  return Tokenizer(bytes, max_length);
}

Tokenizer Tokenizer::Load(const std::string& path, int max_length) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw TokenizerError(path + ": cannot open tokenizer model");
  std::stringstream bytes;
  bytes << in.rdbuf();
  try {
    return Tokenizer(bytes.str(), max_length);
  } catch (const TokenizerError& e) {
    throw TokenizerError(path + ": " + e.what());
  }
}

void Tokenizer::Save(const std::string& path) const { WriteFileAtomically(path, bytes_); }

int Tokenizer::vocab_size() const { return processor_->GetPieceSize(); }

std::vector<std::string> Tokenizer::Pieces(std::string_view text) const {
  std::vector<std::string> pieces;
  processor_->Encode(NormalizeText(text), &pieces).IgnoreError();
  return pieces;
}

std::vector<int> Tokenizer::Ids(std::string_view text) const {
  std::vector<int> ids;
  processor_->Encode(NormalizeText(text), &ids).IgnoreError();
  return ids;
}

int Tokenizer::EncodePadded(std::string_view text, int32_t* out) const {
  const std::vector<int> ids = Ids(text);
  const int length = static_cast<int>(ids.size()) + 2;
  if (length > max_length_) {
    throw TokenizerError("tokenizer: \"" + std::string(text) + "\" needs " + std::to_string(length) +
                         " ids, more than max_length " + std::to_string(max_length_));
  }
  out[0] = kBosId;
  std::copy(ids.begin(), ids.end(), out + 1);
  out[length - 1] = kEosId;
  std::fill(out + length, out + max_length_, kPadId);
  return length;
}

std::string Tokenizer::Decode(const int32_t* ids, int count) const {
  std::vector<int> pieces;
  for (int i = 0; i < count && ids[i] != kEosId; ++i) {
    if (ids[i] == kBosId || ids[i] == kPadId) continue;
    if (ids[i] < 0 || ids[i] >= vocab_size()) continue;  // not a piece of this model
    pieces.push_back(ids[i]);
  }
  std::string text;
  processor_->Decode(pieces, &text).IgnoreError();
  return text;
}

int Tokenizer::CountUnknown(std::string_view text) const {
  int unknown = 0;
  for (int id : Ids(text)) unknown += processor_->IsUnknown(id) ? 1 : 0;
  return unknown;
}

std::string Tokenizer::IdToPiece(int id) const {
  if (id < 0 || id >= vocab_size()) return "<invalid>";
  return processor_->IdToPiece(id);
}

std::vector<std::string> GrammarCorpus() {
  WorldState all;
  all.num_blocks = kNumColors;
  for (int c = 0; c < kNumColors; ++c) all.colors[c] = static_cast<Color>(c);
  std::vector<std::string> corpus;
  for (const Goal& goal : Oracle(EnvConfig{}).Candidates(all)) {
    for (const Phrasing& phrasing : AllPhrasings(goal.kind)) {
      if (SplitOf(phrasing) == PhrasingSplit::kTrain) corpus.push_back(NormalizeText(Realize(goal, phrasing)));
    }
  }
  return corpus;
}

}  // namespace higher
