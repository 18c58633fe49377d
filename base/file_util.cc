#include "base/file_util.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace higher {

namespace {

constexpr size_t kFlushBytes = 1 << 16;
// What AtomicFile appends to its target's name for the temporary (mkstemp fills the Xs). The
// program's own marker, so that a user's "results.tmp.backup" is never taken for one.
constexpr char kTemporarySuffix[] = ".higher-tmp.XXXXXX";
constexpr size_t kTemporaryMarker = 12;  // ".higher-tmp.", then mkstemp's six characters

// Writes everything or returns errno.
int WriteAll(int fd, const char* data, size_t size) {
  size_t written = 0;
  while (written < size) {
    const ssize_t n = write(fd, data + written, size - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return n < 0 ? errno : EIO;
    written += static_cast<size_t>(n);
  }
  return 0;
}

}  // namespace

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  // A unique temporary beside the target, so the rename stays within one file system.
  temporary_ = path_ + kTemporarySuffix;
  fd_ = mkstemp(temporary_.data());
  if (fd_ < 0) throw FileError(path_ + ": cannot create a temporary file: " + std::strerror(errno));
  fchmod(fd_, 0644);
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) {
    close(fd_);
    std::remove(temporary_.c_str());
  }
}

void AtomicFile::Write(const std::string& data) {
  if (fd_ < 0) throw FileError(path_ + ": write after commit");
  // Small pieces are batched; a large one goes out as it is, without a copy.
  const bool large = data.size() >= kFlushBytes;
  if (!large) buffer_ += data;
  if (buffer_.size() < kFlushBytes && !large) return;
  int error = WriteAll(fd_, buffer_.data(), buffer_.size());
  buffer_.clear();
  if (error == 0 && large) error = WriteAll(fd_, data.data(), data.size());
  if (error != 0) throw FileError(path_ + ": cannot write: " + std::strerror(error));
}

void AtomicFile::Commit() {
  if (fd_ < 0) throw FileError(path_ + ": committed twice");
  int error = WriteAll(fd_, buffer_.data(), buffer_.size());
  buffer_.clear();
  if (error == 0 && fsync(fd_) != 0) error = errno;
  close(fd_);
  fd_ = -1;
  if (error == 0 && std::rename(temporary_.c_str(), path_.c_str()) != 0) error = errno;
  if (error != 0) {
    std::remove(temporary_.c_str());
    throw FileError(path_ + ": cannot write: " + std::strerror(error));
  }
}

bool ReadFile(const std::string& path, std::string* content) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream bytes;
  bytes << in.rdbuf();
  *content = bytes.str();
  return !in.bad();
}

bool ReadLineBounded(std::istream& in, size_t max_bytes, std::string* line, size_t* length, size_t max_scan) {
  line->clear();
  *length = 0;
  std::istream::sentry ready(in, /*noskipws=*/true);
  if (!ready) return false;
  std::streambuf* buffer = in.rdbuf();
  for (;;) {
    const int c = buffer->sbumpc();
    if (c == std::char_traits<char>::eof()) {
      // A last line without '\n' is a line; nothing read at all is the end.
      in.setstate(*length == 0 ? std::ios::eofbit | std::ios::failbit : std::ios::eofbit);
      return *length > 0;
    }
    if (c == '\n') return true;
    if (line->size() < max_bytes) line->push_back(static_cast<char>(c));
    if (++*length == max_scan) return true;
  }
}

void WriteFileAtomically(const std::string& path, const std::string& content) {
  AtomicFile file(path);
  file.Write(content);
  file.Commit();
}

}  // namespace higher

namespace higher {

DirectoryLock::DirectoryLock(const std::string& directory) {
  const std::string path = directory + "/.lock";
  // Never through a link: as root, a planted `.lock -> /etc/passwd` would get our PID written
  // into it. O_NONBLOCK so that a FIFO planted there cannot stall the open.
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK, 0644);
  if (fd_ < 0 && errno == ELOOP) {
    throw FileError(path + " is a symbolic link, not the run's lock file; remove it (higher never writes through it)");
  }
  if (fd_ < 0) throw FileError(path + ": cannot open the run's lock file: " + std::strerror(errno));
  struct stat status {};
  if (::fstat(fd_, &status) != 0 || !S_ISREG(status.st_mode)) {
    ::close(fd_);
    fd_ = -1;
    throw FileError(path + " is not a regular file, so it cannot be the run's lock file; remove it");
  }
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    // The holder wrote its PID when it took the lock.
    char pid[32] = {};
    const ssize_t n = ::pread(fd_, pid, sizeof(pid) - 1, 0);
    ::close(fd_);
    fd_ = -1;
    if (error == EWOULDBLOCK) {
      const std::string holder = n > 0 ? std::string(pid, static_cast<size_t>(n)) : "unknown";
      throw FileError(directory + " is in use by another higher process (PID " + holder +
                      "); wait for it to end or pick another directory");
    }
    throw FileError(path + ": cannot lock: " + std::strerror(error));
  }
  const std::string mine = std::to_string(::getpid());
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, mine.data(), mine.size(), 0) != static_cast<ssize_t>(mine.size())) {
    ::close(fd_);
    fd_ = -1;
    throw FileError(path + ": cannot write the lock file: " + std::strerror(errno));
  }
}

DirectoryLock::~DirectoryLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock
}

int RemoveStaleTemporaries(const std::string& directory) {
  const std::string marker(kTemporarySuffix, kTemporaryMarker);
  const size_t suffix_length = sizeof(kTemporarySuffix) - 1;
  int removed = 0;
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(directory, error)) {
    const std::string name = entry.path().filename().string();
    const size_t at = name.rfind(marker);
    if (at == std::string::npos || at == 0 || name.size() != at + suffix_length) continue;
    if (entry.is_regular_file() && std::filesystem::remove(entry.path(), error)) ++removed;
  }
  return removed;
}

}  // namespace higher
