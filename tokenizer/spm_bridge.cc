#include "tokenizer/spm_bridge.h"

#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <unordered_map>
#include <vector>

namespace {

char* Copy(const std::string& text) {
  char* buffer = static_cast<char*>(std::malloc(text.size() + 1));
  std::memcpy(buffer, text.data(), text.size());
  buffer[text.size()] = '\0';
  return buffer;
}

class VectorIterator : public sentencepiece::SentenceIterator {
 public:
  explicit VectorIterator(std::vector<std::string> sentences) : sentences_(std::move(sentences)) {}
  bool done() const override { return index_ >= sentences_.size(); }
  void Next() override { ++index_; }
  const std::string& value() const override { return sentences_[index_]; }
  sentencepiece::util::Status status() const override { return {}; }

 private:
  std::vector<std::string> sentences_;
  size_t index_ = 0;
};

const sentencepiece::SentencePieceProcessor* Processor(const void* handle) {
  return static_cast<const sentencepiece::SentencePieceProcessor*>(handle);
}

}  // namespace

extern "C" {

int hspm_train(const char* const* sentences, int sentence_count, const char* const* option_keys,
               const char* const* option_values, int option_count, char** model, size_t* model_size,
               char** error) {
  std::unordered_map<std::string, std::string> options;
  for (int i = 0; i < option_count; ++i) options[option_keys[i]] = option_values[i];
  VectorIterator iterator(std::vector<std::string>(sentences, sentences + sentence_count));
  std::string bytes;
  const auto status = sentencepiece::SentencePieceTrainer::Train(options, &iterator, &bytes);
  if (!status.ok()) {
    *error = Copy(status.ToString());
    return 1;
  }
  *model = static_cast<char*>(std::malloc(bytes.size()));
  std::memcpy(*model, bytes.data(), bytes.size());
  *model_size = bytes.size();
  return 0;
}

int hspm_load(const char* model, size_t model_size, void** processor, char** error) {
  auto* loaded = new sentencepiece::SentencePieceProcessor();
  const auto status = loaded->LoadFromSerializedProto(std::string(model, model_size));
  if (!status.ok()) {
    delete loaded;
    *error = Copy(status.ToString());
    return 1;
  }
  *processor = loaded;
  return 0;
}

void hspm_free(void* processor) { delete static_cast<sentencepiece::SentencePieceProcessor*>(processor); }
void hspm_free_buffer(char* buffer) { std::free(buffer); }

int hspm_piece_size(const void* processor) { return Processor(processor)->GetPieceSize(); }
int hspm_pad_id(const void* processor) { return Processor(processor)->pad_id(); }
int hspm_unk_id(const void* processor) { return Processor(processor)->unk_id(); }
int hspm_bos_id(const void* processor) { return Processor(processor)->bos_id(); }
int hspm_eos_id(const void* processor) { return Processor(processor)->eos_id(); }
int hspm_is_unknown(const void* processor, int id) { return Processor(processor)->IsUnknown(id) ? 1 : 0; }
const char* hspm_id_to_piece(const void* processor, int id) { return Processor(processor)->IdToPiece(id).c_str(); }

int hspm_encode(const void* processor, const char* text, int* ids, int capacity) {
  std::vector<int> pieces;
  Processor(processor)->Encode(text, &pieces).IgnoreError();
  for (int i = 0; i < static_cast<int>(pieces.size()) && i < capacity; ++i) ids[i] = pieces[i];
  return static_cast<int>(pieces.size());
}

int hspm_decode(const void* processor, const int* ids, int count, char** text, char** error) {
  std::string decoded;
  const auto status = Processor(processor)->Decode(std::vector<int>(ids, ids + count), &decoded);
  if (!status.ok()) {
    *error = Copy(status.ToString());
    return 1;
  }
  *text = Copy(decoded);
  return 0;
}
}
