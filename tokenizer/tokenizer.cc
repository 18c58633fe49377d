#include "tokenizer/tokenizer.h"

#include <dlfcn.h>
#include <unistd.h>

#include <mutex>
#include <set>
#include <type_traits>
#include <unordered_map>
#include <utility>

#include "base/file_util.h"
#include "base/config_fields.h"
#include "base/json_fields.h"
#include "base/text_util.h"
#include "tokenizer/spm_bridge.h"

namespace higher {
namespace {

// RTLD_DEEPBIND keeps SentencePiece bound to its own protobuf when libtorch's is in the process.
// AddressSanitizer refuses DEEPBIND; its build (HIGHER_SANITIZE) has no torch, so none is needed.
#if defined(__SANITIZE_ADDRESS__)
constexpr int kBridgeOpenFlags = RTLD_NOW | RTLD_LOCAL;
#else
constexpr int kBridgeOpenFlags = RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND;
#endif

// The bridge's functions, resolved once from libhigher_spm.so (see spm_bridge.h for why it is
// loaded apart).
struct Bridge {
  decltype(&hspm_train) train;
  decltype(&hspm_load) load;
  decltype(&hspm_free) free;
  decltype(&hspm_free_buffer) free_buffer;
  decltype(&hspm_piece_size) piece_size;
  decltype(&hspm_pad_id) pad_id;
  decltype(&hspm_unk_id) unk_id;
  decltype(&hspm_bos_id) bos_id;
  decltype(&hspm_eos_id) eos_id;
  decltype(&hspm_is_unknown) is_unknown;
  decltype(&hspm_id_to_piece) id_to_piece;
  decltype(&hspm_encode) encode;
  decltype(&hspm_decode) decode;
};

// Where the bridge may be: $HIGHER_SPM_LIBRARY, beside the executable, the build folder.
std::vector<std::string> BridgePaths() {
  std::vector<std::string> paths;
  if (const char* path = std::getenv("HIGHER_SPM_LIBRARY")) paths.push_back(path);
  char executable[4096];
  const ssize_t n = readlink("/proc/self/exe", executable, sizeof(executable) - 1);
  if (n > 0) {
    std::string folder(executable, n);
    folder = folder.substr(0, folder.rfind('/'));
    paths.push_back(folder + "/libhigher_spm.so");
  }
  paths.push_back(HIGHER_SPM_BUILD_PATH);
  return paths;
}

const Bridge& LoadBridge() {
  static Bridge bridge;
  static std::string failure;
  static std::once_flag once;
  std::call_once(once, [] {
    void* library = nullptr;
    std::string tried;
    for (const std::string& path : BridgePaths()) {
      library = dlopen(path.c_str(), kBridgeOpenFlags);
      if (library != nullptr) break;
      tried += "\n  " + path + ": " + dlerror();
    }
    if (library == nullptr) {
      failure = "tokenizer: cannot load libhigher_spm.so (set HIGHER_SPM_LIBRARY); tried:" + tried;
      return;
    }
    auto resolve = [&](auto* function, const char* name) {
      *function = reinterpret_cast<std::remove_pointer_t<decltype(function)>>(dlsym(library, name));
      if (*function == nullptr && failure.empty()) failure = std::string("tokenizer: libhigher_spm.so lacks ") + name;
    };
    resolve(&bridge.train, "hspm_train");
    resolve(&bridge.load, "hspm_load");
    resolve(&bridge.free, "hspm_free");
    resolve(&bridge.free_buffer, "hspm_free_buffer");
    resolve(&bridge.piece_size, "hspm_piece_size");
    resolve(&bridge.pad_id, "hspm_pad_id");
    resolve(&bridge.unk_id, "hspm_unk_id");
    resolve(&bridge.bos_id, "hspm_bos_id");
    resolve(&bridge.eos_id, "hspm_eos_id");
    resolve(&bridge.is_unknown, "hspm_is_unknown");
    resolve(&bridge.id_to_piece, "hspm_id_to_piece");
    resolve(&bridge.encode, "hspm_encode");
    resolve(&bridge.decode, "hspm_decode");
  });
  if (!failure.empty()) throw TokenizerError(failure);
  return bridge;
}

// Takes a bridge error message.
std::string TakeError(char* error) {
  std::string message = error != nullptr ? error : "unknown error";
  LoadBridge().free_buffer(error);
  return message;
}

}  // namespace

const std::vector<ConfigField<TokenizerConfig>>& TokenizerConfigFields() {
  using C = TokenizerConfig;
  static const std::vector<ConfigField<C>> fields = {
      IntKey("vocab_size", &C::vocab_size, 8, 100000),
      TextKey("model_type", &C::model_type, {"unigram", "bpe", "word", "char"}),
      IntKey("max_length", &C::max_length, 3, 512),
  };
  return fields;
}

TokenizerConfig TokenizerConfigFromJson(const nlohmann::json& json, const std::string& where) {
  return ConfigFromJson(TokenizerConfigFields(), json, where);
}

nlohmann::json TokenizerConfigToJson(const TokenizerConfig& config) { return FieldsToJson(TokenizerConfigFields(), config); }

Tokenizer::Tokenizer(std::string bytes, int max_length) : bytes_(std::move(bytes)), max_length_(max_length) {
  if (max_length_ < 3) throw TokenizerError("tokenizer: max_length must be at least 3");
  const Bridge& spm = LoadBridge();
  char* error = nullptr;
  if (spm.load(bytes_.data(), bytes_.size(), &processor_, &error) != 0) {
    throw TokenizerError("tokenizer: not a SentencePiece model: " + TakeError(error));
  }
  // The ids the rest of the project relies on.
  if (spm.pad_id(processor_) != kPadId || spm.unk_id(processor_) != kUnkId || spm.bos_id(processor_) != kBosId ||
      spm.eos_id(processor_) != kEosId) {
    spm.free(processor_);
    processor_ = nullptr;
    throw TokenizerError("tokenizer: the model's special ids are not pad 0, unk 1, bos 2, eos 3");
  }
}

Tokenizer::Tokenizer(Tokenizer&& other) noexcept
    : bytes_(std::move(other.bytes_)), max_length_(other.max_length_), processor_(std::exchange(other.processor_, nullptr)) {}

Tokenizer& Tokenizer::operator=(Tokenizer&& other) noexcept {
  if (this != &other) {
    if (processor_ != nullptr) LoadBridge().free(processor_);
    bytes_ = std::move(other.bytes_);
    max_length_ = other.max_length_;
    processor_ = std::exchange(other.processor_, nullptr);
  }
  return *this;
}

Tokenizer::~Tokenizer() {
  if (processor_ != nullptr) LoadBridge().free(processor_);
}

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
  std::vector<const char*> sentence_pointers, keys, values;
  for (const std::string& sentence : normalized) sentence_pointers.push_back(sentence.c_str());
  for (const auto& [key, value] : options) {
    keys.push_back(key.c_str());
    values.push_back(value.c_str());
  }
  const Bridge& spm = LoadBridge();
  char* model = nullptr;
  size_t model_size = 0;
  char* error = nullptr;
  if (spm.train(sentence_pointers.data(), static_cast<int>(sentence_pointers.size()), keys.data(), values.data(),
                static_cast<int>(keys.size()), &model, &model_size, &error) != 0) {
    throw TokenizerError("tokenizer: training failed: " + TakeError(error));
  }
  std::string bytes(model, model_size);
  spm.free_buffer(model);
  return Tokenizer(std::move(bytes), config.max_length);
}

Tokenizer Tokenizer::FromBytes(const std::string& bytes, int max_length) {
  return Tokenizer(bytes, max_length);
}

Tokenizer Tokenizer::Load(const std::string& path, int max_length) {
  std::string bytes;
  if (!ReadFile(path, &bytes)) throw TokenizerError(path + ": cannot open tokenizer model");
  try {
    return Tokenizer(std::move(bytes), max_length);
  } catch (const TokenizerError& e) {
    throw TokenizerError(path + ": " + e.what());
  }
}

void Tokenizer::Save(const std::string& path) const { WriteFileAtomically(path, bytes_); }

int Tokenizer::vocab_size() const { return LoadBridge().piece_size(processor_); }

std::vector<std::string> Tokenizer::Pieces(std::string_view text) const {
  std::vector<std::string> pieces;
  for (int id : Ids(text)) pieces.push_back(IdToPiece(id));
  return pieces;
}

std::vector<int> Tokenizer::Ids(std::string_view text) const {
  const std::string normalized = NormalizeText(text);
  std::vector<int> ids(normalized.size() + 1);
  const int count = LoadBridge().encode(processor_, normalized.c_str(), ids.data(), static_cast<int>(ids.size()));
  ids.resize(count);
  if (count > static_cast<int>(normalized.size()) + 1) {  // never more pieces than bytes, but be safe
    LoadBridge().encode(processor_, normalized.c_str(), ids.data(), count);
  }
  return ids;
}

int Tokenizer::EncodePadded(std::string_view text, int32_t* out) const {
  const std::vector<int> ids = Ids(text);
  const int length = static_cast<int>(ids.size()) + 2;
  if (length > max_length_) {
    throw TokenizerError("tokenizer: " + Quoted(text) + " needs " + std::to_string(length) +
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
  const Bridge& spm = LoadBridge();
  char* text = nullptr;
  char* error = nullptr;
  if (spm.decode(processor_, pieces.data(), static_cast<int>(pieces.size()), &text, &error) != 0) {
    TakeError(error);
    return "";
  }
  std::string decoded(text);
  spm.free_buffer(text);
  return decoded;
}

int Tokenizer::CountUnknown(std::string_view text) const {
  int unknown = 0;
  for (int id : Ids(text)) unknown += LoadBridge().is_unknown(processor_, id);
  return unknown;
}

std::string Tokenizer::IdToPiece(int id) const {
  if (id < 0 || id >= vocab_size()) return "<invalid>";
  return LoadBridge().id_to_piece(processor_, id);
}

}  // namespace higher
