// A thin wrapper over SentencePiece: train from sentences, load from bytes, encode with
// BOS/EOS and padding, decode. The model's bytes travel inside whatever uses them (run
// directories, checkpoints), so a tokenizer can never silently mismatch a model.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/config_fields.h"

namespace higher {

struct TokenizerError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct TokenizerConfig {
  int vocab_size = 128;          // pieces, special ones included; an upper bound (a small corpus may need fewer)
  std::string model_type = "bpe";  // SentencePiece model: bpe, unigram, word or char. BPE at 128
                                   // keeps every grammar word whole; unigram stopped at 62 pieces,
                                   // splitting most words into letters
  int max_length = 24;             // ids per encoded instruction, BOS and EOS included
};
// Every key of the tokenizer section, with its range or choices (base/config_fields.h).
const std::vector<ConfigField<TokenizerConfig>>& TokenizerConfigFields();
TokenizerConfig TokenizerConfigFromJson(const nlohmann::json& json,
                                        const std::string& where = "tokenizer");
nlohmann::json TokenizerConfigToJson(const TokenizerConfig& config);

// Ids of the special pieces, the same in every model this project trains.
constexpr int kPadId = 0;
constexpr int kUnkId = 1;
constexpr int kBosId = 2;
constexpr int kEosId = 3;

class Tokenizer {
 public:
  // Trains on the sentences (normalised first, see NormalizeText); throws TokenizerError.
  static Tokenizer Train(const std::vector<std::string>& sentences, const TokenizerConfig& config);
  // A model from its serialized bytes; throws TokenizerError when they are not a model.
  static Tokenizer FromBytes(const std::string& bytes, int max_length);
  static Tokenizer Load(const std::string& path, int max_length);
  void Save(const std::string& path) const;  // atomically

  Tokenizer(Tokenizer&&) noexcept;
  Tokenizer& operator=(Tokenizer&&) noexcept;
  ~Tokenizer();

  const std::string& bytes() const { return bytes_; }
  int vocab_size() const;
  int max_length() const { return max_length_; }

  // Pieces and ids of the normalised text, without BOS/EOS.
  std::vector<std::string> Pieces(std::string_view text) const;
  std::vector<int> Ids(std::string_view text) const;
  // BOS ids EOS, then kPadId up to max_length, into out[max_length]. Returns the length
  // before padding; throws TokenizerError when the text needs more than max_length ids.
  int EncodePadded(std::string_view text, int32_t* out) const;
  // Text of ids, skipping BOS and padding and stopping at EOS.
  std::string Decode(const int32_t* ids, int count) const;
  // How many pieces of the text the model does not know.
  int CountUnknown(std::string_view text) const;
  std::string IdToPiece(int id) const;

 private:
  Tokenizer(std::string bytes, int max_length);
  std::string bytes_;
  int max_length_;
  void* processor_ = nullptr;  // a SentencePieceProcessor inside libhigher_spm.so (spm_bridge.h)
};

}  // namespace higher
