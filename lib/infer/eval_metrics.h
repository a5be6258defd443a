// The figures `bipm eval` measures on one pair (metric definitions:
// docs/generator.md) and their aggregation over the evaluated pairs. The
// runner (lib/pipeline/eval.h), its result files and shard records share
// these types.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "infer/generator.h"

namespace bipm {

// The image kinds measured; EvalRecord::marks and the key prefixes follow
// this order.
inline constexpr const char* kEvalKinds[] = {"ipm", "generated", "label"};
inline constexpr int kNumEvalKinds = 3;

// Per-image-kind figures; "kind" is one of ipm, generated, label.
struct EvalSummary {
  int pairs = 0;
  bool has_gt = false;
  double wall_seconds = 0;
  double network_seconds = 0;  // time inside the network
  double images_per_second = 0;
  double share_outside_network = 0;  // 1 - network_seconds / wall_seconds
  // Means over pairs, keys like "generated_vs_label.psnr", "ipm_vs_gt.ssim",
  // "generated.homogeneity".
  std::map<std::string, double> aggregate;
  // Per band (index 0 = nearest): "generated.sharpness", "ipm.recall", ...
  std::map<std::string, std::vector<double>> per_band;
  std::vector<double> band_near_m, band_far_m;  // distance range of each band
  std::filesystem::path report_html;
};

// Bands of BEV rows, nearest first: band b covers rows [row_begin, row_end).
struct EvalBand {
  int row_begin, row_end;
};
std::vector<EvalBand> MakeEvalBands(int rows, int count);

// Marking pixels of one kind in one band against the ground-truth markings.
struct MarkingCounts {
  int64_t tp = 0, fp = 0, fn = 0;
};

// What one evaluated pair leaves for the result files: the figures are what
// a shard record stores, so a merge aggregates exactly what a run would.
struct EvalRecord {
  std::string id;
  std::map<std::string, double> values;  // "generated_vs_label.psnr", ...
  // "ipm.sharpness", "ipm.psnr" (vs ground truth, with it): one per band.
  std::map<std::string, std::vector<double>> band_values;
  std::vector<std::vector<MarkingCounts>> marks;  // [kind][band]
  std::vector<uint8_t> paired_png;                // kept only for report.html
};

// One pair's images: BEVs CV_8UC3, masks CV_8U (non-zero = inside); gt and
// gtmark are empty without ground truth.
struct EvalImages {
  cv::Mat front, ipm, label, mask, gt, gtmark, generated;
};

// What the measurement needs beyond the images.
struct MetricSettings {
  std::vector<EvalBand> bands;
  int paint_threshold = 0;  // EvalOptions::paint_threshold
  int paint_contrast = 0;   // EvalOptions::paint_contrast
  bool has_gt = false;
  bool has_gtmark = false;
};

// Fills record->values, band_values and marks from the pair's images.
void MeasurePair(const EvalImages& images, const MetricSettings& settings, EvalRecord* record);

// The aggregate and per-band figures of `records` (in order; NaN values,
// e.g. of an empty mask, are left out of the means; marking rates pool the
// counts) and the distance range of each band. Timing is left at zero.
EvalSummary AggregateEvalRecords(const std::vector<std::shared_ptr<EvalRecord>>& records,
                                 const GeneratorDatasetSpec& spec, int bands, bool has_gt,
                                 bool has_gtmark);

}  // namespace bipm
