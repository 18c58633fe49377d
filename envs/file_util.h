// Files the project writes are never left half-written: content goes to a temporary file in
// the same folder, is flushed to disk, then renamed over the target.
#pragma once

#include <stdexcept>
#include <string>

namespace higher {

struct FileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Throws FileError naming the path; on failure the target is untouched and no temporary remains.
void WriteFileAtomically(const std::string& path, const std::string& content);

}  // namespace higher
