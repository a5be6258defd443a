// `--shard K/N`: which contiguous block of a command's work list this process
// does. Shared by `bipm pairs`, `bipm ipm` and `bipm eval`, so the three
// commands parse, validate and cut their work lists the same way.
//
// K is 0-based (0 <= K < N), like SLURM_ARRAY_TASK_ID of `sbatch --array=0-(N-1)`.
// Shard K of a list of n items is the block [n*K/N, n*(K+1)/N): blocks are
// contiguous (a shard of `pairs` is a range of traversals and times), cover the
// list exactly once, and differ in size by at most one item.
#pragma once

#include <yaml-cpp/yaml.h>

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

// The "format" of a shard record. Records of older versions (line-based,
// first line "bipm-<stage>-shard 1") are refused: re-run the shard.
inline constexpr const char* kShardRecordFormat = "bipm-shard-record 2";

// The record of one shard, the same for every stage (pairs, ipm, eval): a
// YAML map (yaml-cpp) of the common fields, the stage's payload, and a last
// "complete: true" (a cut file is detected). See docs/cluster.md.
struct ShardRecord {
  std::string stage;  // "pairs", "ipm", "eval"
  ShardSpec shard;    // K/N
  // Hash of the whole work list and of the options it was made with: shards
  // of other inputs or options have another one.
  std::string digest;
  int64_t begin = 0, end = 0;  // the shard's block [begin, end) of the work list
  int64_t items = 0;           // items of the whole work list
  // Files the shard wrote, relative to the output directory; the merge checks
  // that each is there.
  std::vector<std::string> files;
  // What only the stage's merger reads (a YAML map, or null).
  YAML::Node payload;

  std::string ToYaml() const;
  // Throws InputError naming `source`: not YAML, an older record format,
  // a field missing or of the wrong type, a cut file, an inconsistent block.
  static ShardRecord Parse(const std::string& text, const std::string& source);
};

// Writes `record` to out/.shards/<K>-of-<N>.txt (atomic).
void WriteShardRecord(const std::filesystem::path& out, const ShardRecord& record);

// What checking the N shard records of one output found (`bipm merge`
// reports it).
struct ShardMergeResult {
  int64_t items = 0;                  // items of the whole work list (0 when unknown)
  bool complete = false;              // every shard present, consistent, its files there
  std::vector<int> resubmit;          // shards to run again, sorted
  std::vector<std::string> problems;  // one line each, naming the shard

  // Adds the problem line "shard k/n: <problem>" and k to resubmit (sorted,
  // each shard once).
  void Fail(int k, int n, const std::string& problem);
};

// The stage of the first of `paths` that parses as a shard record, else the
// stage an older record names on its first line; "" when none does.
std::string ShardRecordsStage(const std::map<int, std::filesystem::path>& paths);

// The block check of the N shards of output `out` (`paths`: K -> record
// file) of stage `stage`, before any stage-specific check: every record
// present and parsable, of `stage` and of its own K/N, with the digest most
// records agree on, its range the block ShardSpec{K, N}.Range(items) of the
// same work list (so the ranges tile [0, items) exactly), every file it
// lists present under `out`. records[k] is the record of shard k, or empty
// when that shard fails (it is then in result.resubmit, with its problem).
// result.complete is left false: the stage's merger sets it.
ShardMergeResult CheckShardBlock(const std::filesystem::path& out, int n,
                                 const std::map<int, std::filesystem::path>& paths,
                                 const std::string& stage,
                                 std::vector<std::optional<ShardRecord>>* records);

// Parses "K/N" (decimal, no spaces). Throws Error with the text on failure.
ShardSpec ParseShard(const std::string& text);

}  // namespace bipm
