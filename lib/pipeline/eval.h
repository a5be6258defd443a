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

#include "core/option_fields.h"
#include "core/shard.h"
#include "infer/eval_metrics.h"

namespace bipm {

struct EvalOptions {
  std::filesystem::path model;    // MODEL.onnx (with MODEL.onnx.yaml beside it); required
  std::filesystem::path dataset;  // dataset root with dataset.yaml; required
  std::string split = "test";     // reads <split>_A, _B, _ipm, _mask [, _gt, _gtmark]
  std::filesystem::path out;      // output directory; required
  int max_pairs = 0;              // 0 = every pair of the split
  int bands = 4;                  // distance bands (equal groups of BEV rows)
  int paint_threshold = 170;      // marking detector: grey level >= this ...
  int paint_contrast = 25;        // ... and >= this above the local (31x31 box) mean
  int report_images = 12;         // pairs shown inline in report.html
  int pipeline_tokens = 4;        // pairs in flight in the TBB pipeline
  // --shard K/N: evaluate block K of the sorted pair ids (core/shard.h),
  // write its generated/ and pairs/ images and the shard record
  // OUT/.shards/K-of-N.txt (exact per-pair values); `bipm merge OUT` writes
  // metrics.csv, bands.csv, summary.json and report.html. Default: not sharded.
  ShardSpec shard;

  // The one list of the fields (core/option_fields.h): the CLI, Validate,
  // the options of summary.json and of a shard record, and the shard digest
  // (kOutput: the model and dataset are known by their paths only).
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("model", model, "exported generator MODEL.onnx").Required());
    visit(Field("dataset", dataset, "dataset root (with dataset.yaml)").Required());
    visit(Field("split", split, "split to evaluate").Check([](const std::string& s) {
      BIPM_CHECK(!s.empty() && s.find('/') == std::string::npos, "bad split '", s, "'");
    }));
    visit(Field("out", out, "output directory").Required().Role(FieldRole::kRun));
    visit(Field("max_pairs", max_pairs, "evaluate at most N pairs (0 = all)").Range(0, 1e9));
    visit(Field("bands", bands, "distance bands").Range(1, 64));
    visit(Field("paint_threshold", paint_threshold, "marking detector: minimum grey level")
              .Range(0, 255));
    visit(Field("paint_contrast", paint_contrast,
                "marking detector: minimum grey level above the 31x31 local mean")
              .Range(0, 255));
    visit(
        Field("report_images", report_images, "pairs shown inline in report.html").Range(0, 1000));
    // Recorded, not in the digest: the pairs in flight change no output byte.
    visit(Field("pipeline_tokens", pipeline_tokens, "pairs in flight in the pipeline")
              .Flag("--tokens")
              .Role(FieldRole::kRecord)
              .Range(1, 64));
  }

  void Validate() const;  // throws Error naming the option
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
