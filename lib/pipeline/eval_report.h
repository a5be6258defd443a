// report.html of `bipm eval`: one self-contained page (paired images inline
// as base64 PNG, per-band charts as inline SVG), so it can be mailed or
// opened from an archive without the output directory. Internal to lib/pipeline.
#pragma once

#include <filesystem>
#include <memory>
#include <vector>

#include "infer/eval_metrics.h"
#include "pipeline/eval.h"

namespace bipm {

// Writes the report of `summary` to `path`; records with a paired_png are
// shown in order.
void WriteEvalReport(const std::filesystem::path& path, const EvalOptions& options,
                     const EvalSummary& summary,
                     const std::vector<std::shared_ptr<EvalRecord>>& records, int skipped,
                     bool has_gtmark);

}  // namespace bipm
