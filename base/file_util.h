// Files the project writes are never left half-written: content goes to a temporary file in
// the same folder, is flushed to disk, then renamed over the target.
#pragma once

#include <cstddef>
#include <istream>
#include <stdexcept>
#include <string>

namespace higher {

struct FileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Throws FileError naming the path; on failure the target is untouched and no temporary remains.
void WriteFileAtomically(const std::string& path, const std::string& content);

// The whole file, bytes as they are; false when it cannot be opened or read (callers name the
// file in their own error).
bool ReadFile(const std::string& path, std::string* content);

// One line of `in`, without its '\n', into *line. Of a line longer than max_bytes only the first
// max_bytes are kept and the rest is read past, so a 50 MB line costs max_bytes of memory; *length
// is the line's whole length (callers refuse the line when it exceeds *line's). False at the end.
// max_scan bounds the reading past: a line that reaches it (an endless one, /dev/zero) returns
// with *length = max_scan and the rest unread.
bool ReadLineBounded(std::istream& in, size_t max_bytes, std::string* line, size_t* length,
                     size_t max_scan = static_cast<size_t>(-1));

}  // namespace higher

namespace higher {

// A file written in pieces and published whole: Write appends to a temporary beside the
// target; Commit flushes, syncs and renames it; destroying an uncommitted one removes it.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);  // throws FileError
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void Write(const std::string& data);  // throws FileError
  void Commit();                        // throws FileError
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::string temporary_;
  int fd_ = -1;
  std::string buffer_;  // batched writes: one syscall per 64 kB
};

}  // namespace higher

namespace higher {

// An advisory lock (flock) on a directory, held for the object's life, so that two processes
// never write one run: the lock file is `.lock` inside it and holds the holder's PID. A second
// holder, in this process or another, gets a FileError naming the directory and that PID. The
// operating system releases the lock when the process ends, killed or not.
class DirectoryLock {
 public:
  explicit DirectoryLock(const std::string& directory);  // the directory must exist
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

// Removes what AtomicFile leaves in `directory` when its process is killed mid-write (files named
// `NAME.higher-tmp.XXXXXX`); only for a directory whose DirectoryLock the caller holds, so that no
// other process is writing one of them. Returns how many were removed.
int RemoveStaleTemporaries(const std::string& directory);

}  // namespace higher
