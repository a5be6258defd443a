// `--shard K/N`: which contiguous block of a command's work list this process
// does. Shared by `bipm pairs`, `bipm ipm` and `bipm eval`, so the three
// commands parse, validate and cut their work lists the same way.
//
// K is 0-based (0 <= K < N), like SLURM_ARRAY_TASK_ID of `sbatch --array=0-(N-1)`.
// Shard K of a list of n items is the block [n*K/N, n*(K+1)/N): blocks are
// contiguous (a shard of `pairs` is a range of traversals and times), cover the
// list exactly once, and differ in size by at most one item.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/files.h"

namespace bipm {

struct ShardSpec {
  int index = 0;  // K, 0-based
  int count = 0;  // N; 0 = not sharded (the whole work list, dataset-level files written)

  bool enabled() const { return count > 0; }
  // "K/N", or "" when not sharded.
  std::string ToString() const;
  // Throws Error naming `command` unless disabled or 0 <= K < N <= kMaxShards.
  void Validate(const std::string& command) const;
  // [begin, end) of the block of a work list of `items` items; the whole list
  // when not sharded.
  std::pair<size_t, size_t> Range(size_t items) const;
  // The shard that owns item `position` of a list of `items` items.
  int OwnerOf(size_t position, size_t items) const;

  static constexpr int kMaxShards = 100000;
};

// Folder of the shard records inside an output directory, and the record of
// one shard: ".shards/<K>-of-<N>.txt". A shard writes its record after all
// its outputs, so the record marks the shard done; `bipm merge` reads them.
inline constexpr const char* kShardsDir = ".shards";
std::string ShardRecordName(const ShardSpec& shard);

// What checking the N shard records of one output found (each command's
// merger fills it; `bipm merge` reports it).
struct ShardMergeResult {
  int64_t items = 0;                  // items of the whole work list (0 when unknown)
  bool complete = false;              // every shard present, consistent, its files there
  std::vector<int> resubmit;          // shards to run again, sorted
  std::vector<std::string> problems;  // one line each, naming the shard
};

// Reads the records of shards 0..n-1 (`paths`: shard -> record file) with
// parse(text, path, k) -> Record (a type with a `digest` field, the hash of the
// work list and options it was made from). A missing or unparsable record
// leaves records[k] empty and adds a problem naming the shard. Returns the
// digest most records agree on ("" when there is none): a record with another
// one was made from other inputs or options.
template <typename Record, typename Parse>
std::string ReadShardRecords(int n, const std::map<int, std::filesystem::path>& paths, Parse parse,
                             std::vector<std::optional<Record>>* records,
                             std::vector<std::string>* problems) {
  records->assign(n, std::nullopt);
  std::map<std::string, int> votes;
  for (int k = 0; k < n; ++k) {
    const auto it = paths.find(k);
    if (it == paths.end()) {
      problems->push_back(
          Concat("shard ", k, "/", n, ": no shard record (not run, still running, or failed)"));
      continue;
    }
    try {
      (*records)[k] = parse(ReadFileToString(it->second), it->second.string(), k);
      ++votes[(*records)[k]->digest];
    } catch (const Error& e) {
      problems->push_back(Concat("shard ", k, "/", n, ": ", e.what()));
      (*records)[k].reset();
    }
  }
  std::string digest;
  int most = 0;
  for (const auto& [d, count] : votes) {
    if (count > most) {
      digest = d;
      most = count;
    }
  }
  return digest;
}

// Parses "K/N" (decimal, no spaces). Throws Error with the text on failure.
ShardSpec ParseShard(const std::string& text);

}  // namespace bipm
