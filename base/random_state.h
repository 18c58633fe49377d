// A random stream's state as text (the standard library's own form) and back: what checkpoints
// keep so that a resumed run draws what the uninterrupted one would have.
#pragma once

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

}  // namespace higher
