// A random stream's state as text (the standard library's own form) and back: what checkpoints
// keep so that a resumed run draws what the uninterrupted one would have. And the lock on
// torch's global generator.
#pragma once

#include <mutex>
#include <random>
#include <sstream>
#include <string>

namespace higher {

inline std::string RngState(const std::mt19937_64& rng) {
  std::ostringstream out;
  out << rng;
  return out.str();
}

// False (and *rng unspecified) when `state` is not one RngState wrote.
inline bool SetRngState(const std::string& state, std::mt19937_64* rng) {
  std::istringstream in(state);
  in >> *rng;
  return static_cast<bool>(in);
}

// Networks draw their first weights from torch's one global generator. Whoever seeds it and
// draws holds this lock throughout, so that networks built on two threads at once (two ranks
// in one process) each get their own seed's weights.
inline std::mutex& TorchGeneratorLock() {
  static std::mutex lock;
  return lock;
}

}  // namespace higher
