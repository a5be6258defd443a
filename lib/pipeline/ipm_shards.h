// The shard records of `bipm ipm --shard K/N` (OUT/.shards/K-of-N.txt), their
// merge, and the end of a complete IPM output, sharded or not.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/shard.h"

namespace bipm {

// The stage of ipm shard records.
inline constexpr const char* kIpmStage = "ipm";

// Stands for frames_written in the ipm.yaml template until the output is
// finalized (the count of the whole output, not of one shard).
inline constexpr const char* kFramesWrittenPlaceholder = "{{bipm:ipm:frames_written}}";

// An ipm shard's record: its block, the digest of the whole frame list and
// the ipm.yaml template (so shards of other inputs are told apart), its rows
// of homographies.csv. Stored as a ShardRecord of stage "ipm" (core/shard.h):
// files ipm/<ts>.png and mask/<ts>.png of each row (shard 0 also
// density.png), payload "rows" and "ipm_yaml" (the template).
struct IpmShardRecord {
  ShardSpec shard;
  int64_t begin = 0, end = 0, total = 0;
  std::string digest;
  std::vector<std::string> rows;
  std::string yaml_template;
};

ShardRecord ToShardRecord(const IpmShardRecord& r);
// Throws InputError naming `source` unless `record` is an ipm record.
IpmShardRecord IpmShardRecordFrom(const ShardRecord& record, const std::string& source);
// ToShardRecord(r).ToYaml() and its inverse (throws InputError naming `source`).
std::string FormatIpmShardRecord(const IpmShardRecord& r);
IpmShardRecord ParseIpmShardRecord(const std::string& text, const std::string& source);

// The end of a complete IPM output, sharded or not: homographies.csv (header
// + `rows`, in frame order), ipm.yaml from its template (frames_written =
// rows), and the shard records removed.
void FinalizeIpmOutput(const fs::path& out, const std::vector<std::string>& rows,
                       const std::string& ipm_yaml_template);

// Checks the N shards of an `ipm --shard` output (records: K -> path of
// .shards/K-of-N.txt) and, when complete and not check_only, finalizes it.
ShardMergeResult MergeIpmShards(const fs::path& out, int n, const std::map<int, fs::path>& records,
                                bool check_only);

}  // namespace bipm
