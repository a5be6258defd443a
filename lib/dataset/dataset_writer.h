// Crash-safe, resumable writing of dataset items.
//
// Every file goes through WriteFileAtomic. An item's record
// (.items/<id>.json) is written after all its images, so an item either has a
// record and all its files, or it is regenerated on the next run. Temporary
// files left by a killed run are removed when the writer opens the dataset.
// A writer holds the dataset's lock (dataset_lock.h) for its lifetime, so a
// second writing process stops with an error instead of sharing the folder.
#pragma once

#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/shard.h"
#include "dataset/dataset_lock.h"
#include "dataset/pairs_manifest.h"

namespace bipm {

namespace fs = std::filesystem;

class DatasetWriter {
 public:
  // Creates the dataset folder and takes its lock; throws Error naming the
  // holder when another process has the dataset open. A shard's writer
  // (shard enabled) shares the dataset lock with the other shards and holds
  // its own shard's lock (dataset_lock.h).
  explicit DatasetWriter(fs::path root, const ShardSpec& shard = ShardSpec());
  const fs::path& root() const { return root_; }

  // Deletes WriteFileAtomic temporaries (".<name>.tmp.<pid>.<n>") under the
  // dataset, left behind by an interrupted run. Returns how many.
  int RemoveTemporaries() const;

  // The stored record of an item, or nullopt when absent or unreadable (an
  // unreadable record is reported and treated as absent).
  std::optional<PairRecord> ReadRecord(const std::string& id) const;
  // True when every file the record names exists.
  bool FilesPresent(const PairRecord& record) const;
  // Ids of every stored record, sorted.
  std::vector<std::string> StoredIds() const;

  // Writes an image (PNG, fixed compression, so the bytes depend only on the
  // pixels) at a dataset-relative path, creating its folder.
  void WritePng(const std::string& relative_path, const cv::Mat& image) const;
  void WriteText(const std::string& relative_path, const std::string& text) const;
  // Writes the record last: the item is complete from now on.
  void Commit(const PairRecord& record) const;
  // Removes an item's files and record (e.g. when its split changed).
  void Remove(const PairRecord& record) const;

  fs::path RecordPath(const std::string& id) const;

 private:
  fs::path root_;
  std::unique_ptr<DatasetLock> lock_;
  std::unique_ptr<DatasetLock> shard_lock_;
};

}  // namespace bipm
