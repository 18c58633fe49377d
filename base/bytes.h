// Plain values, vectors of them and strings packed into a byte string, and read back with every
// size checked: the checkpoint sections of the replay buffer and of learned relabel sources.
#pragma once

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace higher {

// FNV-1a, 64 bit, continued from `hash`: the checksum of checkpoints and of generator files.
constexpr uint64_t kChecksumStart = 1469598103934665603ULL;
inline uint64_t Checksum(const char* data, size_t size, uint64_t hash = kChecksumStart) {
  for (size_t i = 0; i < size; ++i) {
    hash ^= static_cast<unsigned char>(data[i]);
    hash *= 1099511628211ULL;
  }
  return hash;
}

template <typename T>
void PutValue(std::string* out, const T& value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));
}
template <typename T>
void PutVector(std::string* out, const std::vector<T>& values) {
  PutValue(out, static_cast<uint64_t>(values.size()));
  out->append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}
inline void PutString(std::string* out, const std::string& bytes) {
  PutValue(out, static_cast<uint64_t>(bytes.size()));
  out->append(bytes);
}

// Reads back what the Put functions wrote, from `offset` on, refusing to run past the end;
// errors name the bytes by `what` (e.g. "replay buffer bytes").
class ByteReader {
 public:
  ByteReader(const std::string& bytes, size_t offset, std::string what)
      : bytes_(bytes), offset_(offset), what_(std::move(what)) {}

  template <typename T>
  T Get() {
    T value;
    Take(&value, sizeof(T));
    return value;
  }
  // A vector of any size, or with expected >= 0 of exactly that many values.
  template <typename T>
  void GetVector(std::vector<T>* values, int64_t expected = -1) {
    const uint64_t size = Get<uint64_t>();
    if (expected >= 0 && size != static_cast<uint64_t>(expected)) {
      throw std::runtime_error(what_ + " have the wrong shape (" + std::to_string(size) + " values where " +
                               std::to_string(expected) + " were expected)");
    }
    if (size > (bytes_.size() - offset_) / sizeof(T)) throw std::runtime_error(what_ + " are truncated");
    values->resize(size);
    Take(values->data(), size * sizeof(T));
  }
  std::string GetString() {
    const uint64_t size = Get<uint64_t>();
    if (size > bytes_.size() - offset_) throw std::runtime_error(what_ + " are truncated");
    std::string out = bytes_.substr(offset_, size);
    offset_ += size;
    return out;
  }

 private:
  void Take(void* out, size_t size) {
    if (size > bytes_.size() - offset_) throw std::runtime_error(what_ + " are truncated");
    std::memcpy(out, bytes_.data() + offset_, size);
    offset_ += size;
  }

  const std::string& bytes_;
  size_t offset_;
  std::string what_;
};

}  // namespace higher
