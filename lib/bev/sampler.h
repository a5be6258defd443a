// Anti-aliased sampling of a raw (demosaiced, distorted) image through a
// BevSamplingMap: the hot loop of IPM and of label stitching.
//
// Where a BEV cell covers many image pixels (the near field) a point sample
// would alias; the sampler reads a box-filtered mip pyramid of the raw image at
// the level of the footprint's minor axis, trilinearly, with up to
// max_anisotropy taps along the major axis (GPU-style anisotropic filtering),
// so each BEV pixel is close to the mean of the image area it covers.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "bev/sampling_map.h"

namespace bipm {

// 2x2 box-filtered pyramid of an 8-bit BGR image. Level k's pixel i covers
// level-0 pixels [2^k i, 2^k (i + 1)); odd sizes replicate the last row/column.
// Build it once per decoded frame and share it between all maps that read it.
class RawPyramid {
 public:
  RawPyramid() = default;
  // Level 0 shares raw_bgr's pixels (no copy). Stops early when a level would
  // be smaller than 2x2.
  RawPyramid(const cv::Mat& raw_bgr, int levels);
  int levels() const { return static_cast<int>(levels_.size()); }
  const cv::Mat& level(int k) const { return levels_[k]; }
  int width() const { return levels_.empty() ? 0 : levels_[0].cols; }
  int height() const { return levels_.empty() ? 0 : levels_[0].rows; }

 private:
  std::vector<cv::Mat> levels_;
};

struct SampleOptions {
  // CV_8U (BGR 8-bit, rounded) or CV_32F (BGR float, 0..255, unrounded).
  int output_depth = CV_8U;
  // Value of invalid cells.
  float fill = 0.f;
};

// bev: rows x cols, CV_8UC3 or CV_32FC3 (reallocated only if needed). The
// pyramid must match the map's image size; levels above the pyramid's top are
// read from its top level.
void SampleBev(const RawPyramid& pyramid, const BevSamplingMap& map, cv::Mat* bev,
               const SampleOptions& options = SampleOptions());

// Convenience: builds the pyramid the map needs, samples, and copies the map's
// validity into *mask (CV_8UC1, 255 = valid) when mask is not null.
cv::Mat SampleBev(const cv::Mat& raw_bgr, const BevSamplingMap& map, cv::Mat* mask = nullptr,
                  const SampleOptions& options = SampleOptions());

}  // namespace bipm
