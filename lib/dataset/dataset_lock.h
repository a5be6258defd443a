// One writing process per dataset directory.
//
// `bipm pairs` takes `<dataset>/.bipm.lock` before it touches anything (it
// deletes temporaries of interrupted runs, which would be the live files of a
// second writer). A second process that finds the lock held stops with an
// Error naming the holder's pid, host and start time; it never waits.
//
// The lock is an flock() on that file, so the kernel releases it when the
// holder dies, whatever kills it: a lock file left by a crashed or SIGKILLed
// run (its pid no longer alive) is stale and is taken over by the next run,
// with a note in the log. The file is removed on a clean release.
//
// Shards of one dataset (`bipm pairs --shard K/N`) write beside each other:
// each holds the dataset lock shared and its own shard lock
// (`.bipm.lock.shard-K-of-N`) exclusive, so shards run together, the same
// shard cannot run twice at once, and an unsharded run or `bipm merge`
// (exclusive) never overlaps any of them.
#pragma once

#include <filesystem>
#include <string>

namespace bipm {

namespace fs = std::filesystem;

class DatasetLock {
 public:
  // Takes the lock of the dataset at `root` (which must exist) for `what`
  // (e.g. "bipm pairs"), or throws Error when another process holds it
  // (shared: when an exclusive holder has it). `file_name` names the lock
  // file inside root.
  DatasetLock(const fs::path& root, const std::string& what, bool shared = false,
              const std::string& file_name = kFileName);
  ~DatasetLock();
  DatasetLock(const DatasetLock&) = delete;
  DatasetLock& operator=(const DatasetLock&) = delete;

  const fs::path& path() const { return path_; }
  static constexpr const char* kFileName = ".bipm.lock";

 private:
  fs::path path_;
  int fd_ = -1;
  bool shared_ = false;
};

}  // namespace bipm
