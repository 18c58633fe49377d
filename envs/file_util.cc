#include "envs/file_util.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace higher {

void WriteFileAtomically(const std::string& path, const std::string& content) {
  // A unique temporary beside the target, so the rename stays within one file system.
  std::string temporary = path + ".tmp.XXXXXX";
  const int fd = mkstemp(temporary.data());
  if (fd < 0) throw FileError(path + ": cannot create a temporary file: " + std::strerror(errno));
  fchmod(fd, 0644);

  size_t written = 0;
  while (written < content.size()) {
    const ssize_t n = write(fd, content.data() + written, content.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    written += static_cast<size_t>(n);
  }
  const int error = written == content.size() ? 0 : errno;
  const bool synced = error == 0 && fsync(fd) == 0;
  close(fd);
  if (!synced || std::rename(temporary.c_str(), path.c_str()) != 0) {
    const int cause = error != 0 ? error : errno;
    std::remove(temporary.c_str());
    throw FileError(path + ": cannot write: " + std::strerror(cause));
  }
}

}  // namespace higher
