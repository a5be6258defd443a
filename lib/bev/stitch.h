// Stitching one BEV training label from the views of several frames.
//
// Each candidate frame j of label frame i contributes a "view": its pixels
// resampled onto frame i's BEV grid (by the caller, through the road-plane
// homography and the lens model), with a validity mask and the sampling
// density of every cell (raw image pixels per cell: larger = closer, sharper).
// The stitcher fuses the views per cell by one policy, optionally after
// compensating each frame's exposure against the label built so far, and
// records which frame every cell came from (provenance).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/option_fields.h"

namespace bipm {

enum class FusionPolicy {
  kLatest,  // the paper's rule: later frames overwrite earlier ones
  kBest,    // the view with the highest sampling density wins
  // The K densest views of K distinct time bins; their density-weighted
  // medoid is the reference. The consistent views near the best density,
  // among those and the fusion_views densest views of any frame, are
  // averaged (drops movers and glare, keeps fused's averaging gain).
  kRobust,
  // The K densest views (any frames); the densest is the reference, and the
  // consistent views near its density are averaged: independent sub-pixel
  // phases cancel demosaicing, aliasing and sensor noise.
  kFused,
};
FusionPolicy ParseFusionPolicy(const std::string& name);  // latest|best|robust|fused
std::string FusionPolicyName(FusionPolicy policy);
template <typename E>
struct EnumText;
template <>
struct EnumText<FusionPolicy> {
  static std::string Name(FusionPolicy p) { return FusionPolicyName(p); }
  static FusionPolicy Parse(const std::string& s) { return ParseFusionPolicy(s); }
};

struct StitchOptions {
  FusionPolicy policy = FusionPolicy::kRobust;
  // Views kept per cell by robust and fused (2..16). robust's 12 bins span
  // 3 s: a mover hiding a cell from the nearest viewpoints rarely fills them.
  int robust_views = 12;
  // kRobust keeps at most one view per time bin of this length (seconds), so
  // the K views span K bins: an object moving through a cell occupies a
  // minority of them. 0 = one bin per frame.
  double robust_bin_seconds = 0.25;
  // robust's medoid weighs each view by density^power: 1 lets the few
  // nearest views outvote the rest (a tall vehicle beside the lane hides the
  // road from exactly those), 0 gives every time bin one vote but lets
  // blurred far views pick the cluster. With fusion_views and vote_scale 8,
  // 0.5 measured best over random traffic (docs/pairs.md).
  double vote_density_power = 0.5;
  // robust/fused average the consistent views whose density is at least this
  // share of the densest consistent one: coarser views would only blur.
  double fusion_density_ratio = 0.5;
  // robust also keeps the N densest views of any frame for its average: one
  // view per time bin votes well but averages only a third of the frames that
  // see a cell closely. They never vote. 0 = average the bin views only.
  int fusion_views = 6;
  // A view is consistent when its mean absolute difference from the
  // reference, over the three channels, is at most this many 8-bit levels.
  double consistency_levels = 12.0;
  // robust/fused vote (medoid and consistency test) on a second sample of
  // each view whose footprint covers vote_scale x vote_scale cells, and
  // average the cell-sized samples: sharp near views and blurred far views
  // then agree on road texture and on edges misregistered by a cell, while a
  // mover still changes the coarse value. 1 = vote on the samples themselves.
  // 8 measured best on clean, jitter and random-traffic drives (docs/pairs.md).
  double vote_scale = 8.0;
  bool exposure_compensation = true;  // per-frame gains from overlaps
  // Gains from the joint fit of exposure, vignetting and haze
  // (lib/bev/exposure_fit.h), vignetting removed from the samples; false:
  // pairwise median gains against the label built so far.
  bool photometric_fit = true;
  int min_overlap_cells = 500;   // fewer common cells: the frame keeps the previous gain
  double max_gain = 3.0;         // gains are clamped to [1/max_gain, max_gain]
  double min_density = 0.0;      // samples with a lower density are ignored
  void Validate() const;         // throws Error
  std::string Describe() const;  // canonical text for hashing
  // The one list of these fields (core/option_fields.h).
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("policy", policy, "Fusion per cell: latest (paper) | best | robust | fused"));
    visit(Field("robust_views", robust_views, "Densest views per cell robust and fused keep")
              .Range(2, 16));
    visit(Field("robust_bin_seconds", robust_bin_seconds,
                "The robust policy keeps one view per time bin of this length (0 = per frame)")
              .Range(0, 60));
    visit(Field("vote_density_power", vote_density_power,
                "robust's medoid weighs each view by density^power (0 = one vote per time bin)")
              .Range(0, 2));
    visit(Field("fusion_density_ratio", fusion_density_ratio,
                "robust/fused average consistent views at least this share of the best density")
              .Range(0, 1));
    visit(Field("fusion_views", fusion_views,
                "robust also averages the N densest views of any frame (they do not vote)")
              .Range(0, 16));
    visit(Field("consistency_levels", consistency_levels,
                "robust/fused: a view farther than this (mean abs, 8-bit levels) is an outlier")
              .OpenRange(0, 255));
    visit(Field("vote_scale", vote_scale,
                "robust/fused vote on samples this many cells wide (1 = the cells themselves)")
              .Range(1, 16));
    visit(Field("exposure_compensation", exposure_compensation,
                "Equalise the frames' brightness before stitching")
              .Flag("--no-exposure-compensation"));
    visit(Field("photometric_fit", photometric_fit,
                "Gains from a joint fit of exposure, vignetting and haze (else pairwise medians)")
              .Flag("--no-photometric-fit"));
    visit(Field("min_overlap_cells", min_overlap_cells,
                "Fewer common cells: a frame keeps the previous frame's gain")
              .Range(10, 1e9));
    visit(Field("max_gain", max_gain, "Exposure gains are clamped to [1/max, max]").Range(1, 100));
    visit(Field("min_density", min_density, "Samples with a lower density are ignored")
              .Range(0, 1e9));
  }
};

// One frame's samples on the label grid. All three images are rows x cols.
struct BevView {
  int frame_offset = 0;      // j - i, >= 0, increasing across Add() calls
  double time_offset = 0.0;  // seconds from frame i to frame j (for kRobust's bins)
  cv::Mat bgr;               // CV_8UC3 or CV_32FC3 (0..255)
  cv::Mat valid;             // CV_8UC1, nonzero where the frame sees the cell
  cv::Mat density;           // CV_32FC1, raw pixels per cell; empty = 1 everywhere
  cv::Mat vote;              // CV_32FC3: what robust/fused vote on (vote_scale); empty = bgr
};

// Marks a cell with no sample in the provenance map.
constexpr uint16_t kNoProvenance = 0xFFFF;

struct StitchResult {
  cv::Mat label;              // CV_8UC3 BGR, black where uncovered
  cv::Mat coverage;           // CV_8UC1, 255 where covered
  cv::Mat provenance;         // CV_16UC1, frame offset of the chosen sample, kNoProvenance if none
  cv::Mat density;            // CV_32FC1, density of the chosen sample (0 where uncovered)
  std::vector<int> offsets;   // per added view
  std::vector<double> gains;  // per added view: mean of the channel gains applied
  int frames_used = 0;        // views that supplied at least one cell of the label
  double coverage_fraction = 0.0;  // covered cells / all cells
  double mean_density = 0.0;       // over covered cells
};

// Estimates the per-channel gain that maps `view` onto `reference` (both
// CV_32FC3 in 0..255) from the cells valid in both: the median of the log
// ratios, so that moving objects and glare in a minority of cells do not bias
// it. Dark and saturated samples are ignored. Returns false (gains untouched)
// with fewer than min_cells usable cells.
bool EstimateExposureGain(const cv::Mat& view, const cv::Mat& view_valid, const cv::Mat& reference,
                          const cv::Mat& reference_valid, int min_cells, double gains[3]);

namespace stitch_detail {

// The per-cell slot rule of every policy, on any sample type T with fields
// `density` (float) and `bin` (int32_t): kLatest keeps the last sample, kBest
// the densest (ties to the later one), kRobust and kFused the `slots` densest
// of distinct time bins (kFused: one bin per frame), sorted by decreasing density (ties: the later
// sample first). The order of the kept samples depends only on which are kept, so inserting just
// the survivors, in the same relative order, gives the same slots.
template <typename T>
void InsertRanked(FusionPolicy policy, int slots, T* cell, uint8_t* count, const T& sample) {
  switch (policy) {
    case FusionPolicy::kLatest:
      cell[0] = sample;
      *count = 1;
      return;
    case FusionPolicy::kBest:
      if (*count == 0 || sample.density >= cell[0].density) cell[0] = sample;
      *count = 1;
      return;
    case FusionPolicy::kRobust:
    case FusionPolicy::kFused: {
      // A denser view of a bin already held replaces it.
      int pos = *count;
      for (int k = 0; k < *count; ++k) {
        if (cell[k].bin != sample.bin) continue;
        if (sample.density < cell[k].density) return;
        for (int m = k; m + 1 < *count; ++m) cell[m] = cell[m + 1];
        pos = *count - 1;
        while (pos > 0 && cell[pos - 1].density <= sample.density) {
          cell[pos] = cell[pos - 1];
          --pos;
        }
        cell[pos] = sample;
        return;
      }
      if (*count == slots) {
        if (sample.density < cell[slots - 1].density) return;
        pos = slots - 1;
      } else {
        ++*count;
      }
      while (pos > 0 && cell[pos - 1].density <= sample.density) {
        cell[pos] = cell[pos - 1];
        --pos;
      }
      cell[pos] = sample;
      return;
    }
  }
}

}  // namespace stitch_detail

class LabelStitcher {
 public:
  LabelStitcher(int rows, int cols, const StitchOptions& options);
  // Hands the sample buffer back to this thread's pool (see samples_).
  ~LabelStitcher();
  LabelStitcher(const LabelStitcher&) = default;
  LabelStitcher& operator=(const LabelStitcher&) = default;
  LabelStitcher(LabelStitcher&&) = default;
  LabelStitcher& operator=(LabelStitcher&&) = default;
  // Views must come in increasing frame_offset; the first one is the
  // exposure reference (gain 1).
  void Add(const BevView& view);
  StitchResult Finish() const;

  // Low-level use, for builders that choose the samples themselves
  // (lib/bev/label_builder.h): declare every view first, in increasing
  // offset, with the per-channel gains applied to its samples, then insert
  // gain-applied samples cell by cell (distinct cells may be inserted from
  // different threads).
  void DeclareView(int frame_offset, const double gains[3]);
  // vote: what robust/fused vote on (gain-applied too); null = bgr.
  void InsertSample(int row, int col, const cv::Vec3f& bgr, float density, int frame_offset,
                    double time_offset, const cv::Vec3f* vote = nullptr) {
    Insert(row * cols_ + col, bgr, vote ? *vote : bgr, density, static_cast<uint16_t>(frame_offset),
           TimeBin(frame_offset, time_offset));
  }
  // The time bin of kRobust (kFused: the frame) for a view.
  int32_t TimeBin(int frame_offset, double time_offset) const;
  // Per added or declared view: the gains applied to (B, G, R).
  const std::vector<cv::Vec3d>& channel_gains() const { return channel_gains_; }
  // Samples kept per cell: slots() ranked by the policy (time bins), then
  // fusion_slots() densest of any frame (kRobust only).
  int slots() const { return slots_; }
  int fusion_slots() const { return fusion_slots_; }

 private:
  struct Sample {
    cv::Vec3f bgr;
    cv::Vec3f vote;
    float density;
    uint16_t offset;
    int32_t bin;
  };
  void Insert(int index, const cv::Vec3f& bgr, const cv::Vec3f& vote, float density,
              uint16_t offset, int32_t bin);
  // The value of a cell from its kept samples (sorted by decreasing density).
  struct FusedCell {
    cv::Vec3f bgr;
    int reference = 0;     // the sample the policy trusts most (provenance)
    uint32_t members = 0;  // bit k: candidate k contributed
    int candidates = 0;    // the cell's distinct kept samples
  };
  FusedCell FuseCell(const Sample* cell, int count, const Sample* extra, int extra_count,
                     const Sample** members) const;
  // Current per-cell estimate used as the exposure reference.
  void CurrentEstimate(cv::Mat* bgr, cv::Mat* valid) const;

  int rows_, cols_;
  StitchOptions options_;
  int slots_;         // policy-ranked samples kept per cell
  int fusion_slots_;  // extra densest samples per cell (kRobust)
  // rows*cols*(slots_+fusion_slots_) or more, each part by density. Taken
  // from a per-thread pool: a label's tens of MB are then neither faulted in
  // nor zeroed afresh for every label. Only a cell's first counts_ samples
  // are ever read, so what a buffer held before does not matter.
  std::vector<Sample> samples_;
  static std::vector<std::vector<Sample>>& SamplePool();
  std::vector<uint8_t> counts_;  // policy-ranked samples per cell
  std::vector<uint8_t> fusion_counts_;
  std::vector<int> offsets_;
  std::vector<double> gains_;
  std::vector<cv::Vec3d> channel_gains_;
  double last_gains_[3] = {1.0, 1.0, 1.0};
};

}  // namespace bipm
