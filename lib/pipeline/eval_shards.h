// The shard records of `bipm eval --shard K/N` (OUT/.shards/K-of-N.txt) and
// their merge (MergeEvalShards, declared in pipeline/eval.h). A record (a
// ShardRecord of stage "eval", core/shard.h) holds in its payload every
// evaluated pair's figures exactly (hex floats), so the merged
// metrics.csv and bands.csv equal an unsharded run's. Internal to lib/pipeline.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "infer/eval_metrics.h"
#include "pipeline/eval.h"

namespace bipm {

// Writes the record of shard options.shard of the sorted pair ids `ids`:
// its evaluated pairs `records`, how many of its pairs were skipped and its
// timing.
void WriteEvalShardRecord(const EvalOptions& options, const std::vector<std::string>& ids,
                          const std::vector<std::shared_ptr<EvalRecord>>& records, int skipped,
                          double wall, double network_seconds);

}  // namespace bipm
