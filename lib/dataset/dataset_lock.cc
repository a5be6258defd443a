#include "dataset/dataset_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>

#include "core/error.h"
#include "core/log.h"

namespace bipm {
namespace {

std::string HostName() {
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) != 0) return "unknown";
  return host;
}

std::string NowUtc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

// The holder's description as written by a previous holder, on one line.
std::string ReadHolder(int fd) {
  char buffer[512] = {};
  const ssize_t n = pread(fd, buffer, sizeof(buffer) - 1, 0);
  std::string text = n > 0 ? std::string(buffer, static_cast<size_t>(n)) : std::string();
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  for (char& c : text)
    if (c == '\n') c = ',';
  // Shards hold the lock shared and leave the file empty.
  return text.empty() ? "shards of a sharded run, or an unknown process" : text;
}

}  // namespace

DatasetLock::DatasetLock(const fs::path& root, const std::string& what, bool shared,
                         const std::string& file_name)
    : path_(root / file_name), shared_(shared) {
  // The file can be removed by the releasing holder between our open() and
  // flock(); then we locked an unlinked file and must try again.
  for (int attempt = 0; attempt < 100; ++attempt) {
    const int fd = open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) {
      throw Error(
          Concat(path_.string(), ": cannot create the dataset lock: ", std::strerror(errno)));
    }
    if (flock(fd, (shared ? LOCK_SH : LOCK_EX) | LOCK_NB) != 0) {
      const int error = errno;
      const std::string holder = ReadHolder(fd);
      close(fd);
      if (error == EWOULDBLOCK) {
        throw Error(Concat(root.string(), ": dataset is in use by another process (", holder,
                           "); lock file ", path_.string(),
                           ". Wait for it to finish, or write to another --out"));
      }
      throw Error(Concat(path_.string(), ": cannot lock the dataset: ", std::strerror(error)));
    }
    struct stat held {};
    struct stat named {};
    if (fstat(fd, &held) != 0 || stat(path_.c_str(), &named) != 0 || held.st_ino != named.st_ino ||
        held.st_dev != named.st_dev) {
      close(fd);
      continue;
    }
    if (shared) {
      // Other shards may hold it too: the file names the last exclusive
      // holder (if any) and is left as it is.
      fd_ = fd;
      return;
    }
    if (held.st_size > 0) {
      // Locked nothing holds it: its process died without releasing it.
      LogInfo("taking over the stale dataset lock ", path_.string(), " of ", ReadHolder(fd),
              " (no longer running)");
    }
    const std::string holder =
        Concat("pid ", getpid(), " on ", HostName(), " since ", NowUtc(), " (", what, ")\n");
    if (ftruncate(fd, 0) != 0 ||
        pwrite(fd, holder.data(), holder.size(), 0) != static_cast<ssize_t>(holder.size())) {
      const int error = errno;
      unlink(path_.c_str());
      close(fd);
      throw Error(
          Concat(path_.string(), ": cannot write the dataset lock: ", std::strerror(error)));
    }
    fd_ = fd;
    return;
  }
  throw Error(Concat(path_.string(), ": cannot lock the dataset (lock file keeps changing)"));
}

DatasetLock::~DatasetLock() {
  if (fd_ < 0) return;
  if (shared_) {  // other shards may still hold it
    close(fd_);
    return;
  }
  // Unlink while still holding the lock, so that nobody locks the old file
  // after we let it go (they re-check the inode and retry).
  unlink(path_.c_str());
  close(fd_);
}

}  // namespace bipm
