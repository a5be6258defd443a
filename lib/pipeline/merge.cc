#include "pipeline/merge.h"

#include "pipeline/eval.h"
#include "pipeline/ipm_shards.h"

namespace bipm {

MergeSummary MergeStageShards(const MergeOptions& options) {
  return MergeShards(options, {{kIpmStage, MergeIpmShards}, {kEvalStage, MergeEvalShards}});
}

}  // namespace bipm
