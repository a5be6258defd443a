#include "dataset/dataset_writer.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/files.h"
#include "core/log.h"
#include "robotcar/image.h"

namespace bipm {
namespace {
constexpr const char* kItemsDir = ".items";

bool IsTemporaryName(const std::string& name) {
  return name.size() > 1 && name[0] == '.' && name.find(".tmp.") != std::string::npos;
}
}  // namespace

DatasetWriter::DatasetWriter(fs::path root, const ShardSpec& shard) : root_(std::move(root)) {
  CreateDirectories(root_ / kItemsDir);
  if (!shard.enabled()) {
    lock_ = std::make_unique<DatasetLock>(root_, "bipm pairs");
    return;
  }
  const std::string what = "bipm pairs --shard " + shard.ToString();
  lock_ = std::make_unique<DatasetLock>(root_, what, /*shared=*/true);
  shard_lock_ = std::make_unique<DatasetLock>(
      root_, what, /*shared=*/false,
      Concat(DatasetLock::kFileName, ".shard-", shard.index, "-of-", shard.count));
}

int DatasetWriter::RemoveTemporaries() const {
  int removed = 0;
  std::error_code ec;
  std::vector<fs::path> doomed;
  for (auto it = fs::recursive_directory_iterator(root_, ec); !ec && it != fs::end(it);
       it.increment(ec)) {
    if (it->is_regular_file(ec) && IsTemporaryName(it->path().filename().string())) {
      doomed.push_back(it->path());
    }
  }
  for (const auto& path : doomed) {
    if (fs::remove(path, ec)) ++removed;
  }
  return removed;
}

fs::path DatasetWriter::RecordPath(const std::string& id) const {
  return root_ / kItemsDir / (id + ".json");
}

std::optional<PairRecord> DatasetWriter::ReadRecord(const std::string& id) const {
  const fs::path path = RecordPath(id);
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::nullopt;
  try {
    PairRecord record = ParseRecordJson(ReadFileToString(path), path.string());
    if (record.id != id) throw InputError(path.string(), 1, "record id does not match its file");
    return record;
  } catch (const Error& e) {
    LogWarning("ignoring unreadable item record (it will be regenerated): ", e.what());
    return std::nullopt;
  }
}

bool DatasetWriter::FilesPresent(const PairRecord& record) const {
  std::error_code ec;
  for (const auto& file : record.files) {
    if (!fs::is_regular_file(root_ / file, ec)) return false;
  }
  return true;
}

std::vector<std::string> DatasetWriter::StoredIds() const {
  std::vector<std::string> ids;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(root_ / kItemsDir, ec)) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() == ".json" && !IsTemporaryName(name)) {
      ids.push_back(entry.path().stem().string());
    }
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

void DatasetWriter::WritePng(const std::string& relative_path, const cv::Mat& image) const {
  const fs::path path = root_ / relative_path;
  CreateDirectories(path.parent_path());
  WritePngAtomic(path, image);
}

void DatasetWriter::WriteText(const std::string& relative_path, const std::string& text) const {
  const fs::path path = root_ / relative_path;
  CreateDirectories(path.parent_path());
  WriteFileAtomic(path, text);
}

void DatasetWriter::Commit(const PairRecord& record) const {
  WriteFileAtomic(RecordPath(record.id), FormatRecordJson(record) + "\n");
}

void DatasetWriter::Remove(const PairRecord& record) const {
  std::error_code ec;
  fs::remove(RecordPath(record.id), ec);
  for (const auto& file : record.files) fs::remove(root_ / file, ec);
}

}  // namespace bipm
