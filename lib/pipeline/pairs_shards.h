// Sharded `bipm pairs` runs and `bipm merge`.
//
// A shard run (`--shard K/N`) writes only its own items and, after the last
// of them is committed, a shard record DATASET/.shards/K-of-N.txt
// (core/shard.h's ShardRecord of stage "pairs"): the shard's block of the
// work list, the size and digest of the whole work list and, as its payload,
// the block's ids and hashes and the dataset.yaml template. The dataset-level files
// (manifest.csv, manifest.jsonl, labels.geojson, dataset.yaml) and the removal
// of stale items are left to `bipm merge`, which checks that every shard's
// record is there and agrees with the others (CheckShardBlock), that every item is committed
// with the planned hash and files, and then calls FinalizePairsDataset: the
// very function an unsharded run ends with, so both give the same bytes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/shard.h"
#include "dataset/dataset_writer.h"
#include "dataset/pairs_manifest.h"

namespace bipm {

namespace fs = std::filesystem;

// The stage of pairs shard records.
inline constexpr const char* kPairsStage = "pairs";

struct PairsShardRecord {
  ShardSpec shard;
  uint64_t begin = 0, end = 0;  // the shard's block [begin, end) of the work list
  uint64_t total = 0;           // items in the whole work list
  std::string digest;           // PairsWorkListDigest of the whole work list
  std::vector<std::pair<std::string, std::string>> items;  // (id, hash) of the block, in order
  std::string dataset_yaml_template;                       // see FillPairsDatasetYaml
};

// The ShardRecord of stage "pairs": payload "items" ([id, hash] of the
// block, in order) and "dataset_yaml" (the template). No files: each item's
// files are in its own record, which the merge checks.
ShardRecord ToShardRecord(const PairsShardRecord& record);
// Throws InputError naming `source` unless `record` is a pairs record.
PairsShardRecord FromShardRecord(const ShardRecord& record, const std::string& source);
// ToShardRecord(record).ToYaml(), and its inverse (throws InputError naming
// `source`).
std::string FormatShardRecord(const PairsShardRecord& record);
PairsShardRecord ParseShardRecord(const std::string& text, const std::string& source);

// Incremental digest of the work list: every id in order, then the template.
class PairsWorkListDigest {
 public:
  void AddId(const std::string& id);
  std::string Finish(const std::string& dataset_yaml_template) const;

 private:
  uint64_t hash_ = 0xcbf29ce484222325ULL;
};

// The placeholder of a split's pair count in the dataset.yaml template.
std::string SplitCountPlaceholder(const std::string& split);
// dataset.yaml: the template with each split's count of "ok" records.
std::string FillPairsDatasetYaml(const std::string& dataset_yaml_template,
                                 const std::vector<PairRecord>& records);

struct FinalizeSummary {
  int64_t removed_stale = 0;  // stored items no longer in the work list
  int64_t skipped = 0;
  std::map<std::string, int64_t> skipped_by_reason;
  std::map<std::string, int64_t> pairs_by_split;
};

// The end of every complete dataset, sharded or not: removes stored items not
// among `records` (the whole work list, in order) and any shard records, then
// writes manifest.csv, manifest.jsonl, labels.geojson and dataset.yaml.
FinalizeSummary FinalizePairsDataset(const DatasetWriter& writer,
                                     const std::vector<PairRecord>& records,
                                     const std::string& dataset_yaml_template);

struct MergeOptions {
  // Dataset directory the shards wrote to. Required.
  fs::path dataset;
  // Number of shards N. Default 0: taken from the shard records (they must
  // then all have the same N).
  int shards = 0;
  // Only check and report; write nothing. Default false.
  bool check_only = false;
  // Throws Error naming the option.
  void Validate() const;
};

struct MergeSummary {
  std::string kind;                   // "pairs", "ipm" or "eval": what the shard records are of
  int shards = 0;                     // N
  int64_t items = 0;                  // items of the whole work list (0 when unknown)
  bool complete = false;              // every shard and item present and consistent
  bool written = false;               // the dataset-level files were written
  std::vector<int> resubmit;          // shards to run again, sorted
  std::vector<std::string> problems;  // one line per problem found
  FinalizeSummary finalize;
  // Human-readable result; for an incomplete dataset it ends with the
  // `sbatch --array=` list of the shards to resubmit.
  std::string ToString() const;
};

// The merger of one stage's shard records (ShardRecord::stage): checks the N
// records (K -> path) of `out` and, when complete and not check_only, writes
// the output's aggregate files.
using ShardMerger = std::function<ShardMergeResult(
    const fs::path& out, int n, const std::map<int, fs::path>& records, bool check_only)>;

// Checks the shards of an output directory and, when complete, writes its
// aggregate files (unless check_only): pairs datasets here, other kinds
// through `mergers` (stage of the records -> merger; lib/pipeline's
// MergeStageShards passes the ipm and eval ones, their runners being above
// this layer). An incomplete output is not an exception: see
// summary.complete and summary.resubmit. Throws Error when there is nothing
// to merge.
MergeSummary MergeShards(const MergeOptions& options,
                         const std::map<std::string, ShardMerger>& mergers = {});

}  // namespace bipm
