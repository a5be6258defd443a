// `bipm merge DIR`: the merge of every kind of shard record: pairs datasets
// (pipeline/pairs_shards.h), ipm outputs (pipeline/ipm_shards.h) and eval
// outputs (pipeline/eval.h). See docs/cluster.md.
#pragma once

#include "pipeline/pairs_shards.h"

namespace bipm {

// MergeShards with the mergers of the stages above lib/dataset (ipm, eval)
// handed in. An incomplete output is not an exception: see summary.complete
// and summary.resubmit. Throws Error when there is nothing to merge.
MergeSummary MergeStageShards(const MergeOptions& options);

}  // namespace bipm
