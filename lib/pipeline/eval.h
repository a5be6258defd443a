// `bipm eval`: runs the exported generator over one split of a paired
// dataset and compares generated BEV, homography IPM and stitched label
// (and the ground truth of synthetic traversals). Layout and metric
// definitions: docs/generator.md. The generator and the figures are
// lib/infer's (generator.h, eval_metrics.h); this runner composes them with
// the I/O, the result files and the shard records.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/shard.h"
#include "infer/eval_metrics.h"

namespace bipm {

struct EvalOptions {
  std::filesystem::path model;    // MODEL.onnx (with MODEL.onnx.yaml beside it); required
  std::filesystem::path dataset;  // dataset root with dataset.yaml; required
  std::string split = "test";     // reads <split>_A, _B, _ipm, _mask [, _gt, _gtmark]
  std::filesystem::path out;      // output directory; required
  int max_pairs = 0;              // 0 = every pair of the split
  int bands = 4;                  // distance bands (equal groups of BEV rows), 1..64
  int paint_threshold = 170;      // marking detector: grey level >= this ...
  int paint_contrast = 25;        // ... and >= this above the local (31x31 box) mean
  int report_images = 12;         // pairs shown inline in report.html (0..1000)
  int pipeline_tokens = 4;        // pairs in flight in the TBB pipeline, 1..64
  // --shard K/N: evaluate block K of the sorted pair ids (core/shard.h),
  // write its generated/ and pairs/ images and the shard record
  // OUT/.shards/K-of-N.txt (exact per-pair values); `bipm merge OUT` writes
  // metrics.csv, bands.csv, summary.json and report.html. Default: not sharded.
  ShardSpec shard;
  void Validate() const;  // throws Error
};

EvalSummary RunEval(const EvalOptions& options);

// The stage of eval shard records (core/shard.h's ShardRecord).
inline constexpr const char* kEvalStage = "eval";
// Checks the N eval shard records (K -> path) of `out` and, when complete and
// not check_only, writes the aggregate files with the function an unsharded
// run ends with: metrics.csv and bands.csv are byte-identical to an unsharded
// run; summary.json and report.html too except the timing figures (sums over
// the shards). Reads the dataset's dataset.yaml (the path in the records).
ShardMergeResult MergeEvalShards(const std::filesystem::path& out, int n,
                                 const std::map<int, std::filesystem::path>& records,
                                 bool check_only);

}  // namespace bipm
