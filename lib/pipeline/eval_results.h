// The result files of `bipm eval` (layout: docs/generator.md): metrics.csv,
// bands.csv, summary.json and report.html, written by an unsharded run and
// by a merge of eval shards alike so that the two agree byte for byte.
// Internal to lib/pipeline.
#pragma once

#include <memory>
#include <vector>

#include "infer/eval_metrics.h"
#include "infer/generator.h"
#include "pipeline/eval.h"

namespace bipm {

// How the records came about: what summary.json and the report say besides
// the figures.
struct EvalRunFacts {
  int skipped = 0;  // pairs that could not be read
  bool has_gt = false;
  bool has_gtmark = false;
  double wall_seconds = 0;
  double network_seconds = 0;
};

// Aggregates `records` (the evaluated pairs, in order; at least one) and
// writes the four files into options.out.
EvalSummary WriteEvalResults(const EvalOptions& options, const GeneratorDatasetSpec& spec,
                             const std::vector<std::shared_ptr<EvalRecord>>& records,
                             const EvalRunFacts& facts);

}  // namespace bipm
