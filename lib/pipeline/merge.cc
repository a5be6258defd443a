#include "pipeline/merge.h"

#include "pipeline/eval.h"
#include "pipeline/ipm_shards.h"

namespace bipm {

MergeSummary MergeStageShards(const MergeOptions& options) {
  return MergeShards(options,
                     {{kIpmShardFormat, MergeIpmShards}, {kEvalShardFormat, MergeEvalShards}});
}

}  // namespace bipm
