// Anti-aliased sampling of a raw (demosaiced, distorted) image through a
// BevSamplingMap: the hot loop of IPM and of label stitching.
//
// Where a BEV cell covers many image pixels (the near field) a point sample
// would alias; the sampler reads a box-filtered mip pyramid of the raw image at
// the level of the footprint's minor axis, trilinearly, with up to
// max_anisotropy taps along the major axis (GPU-style anisotropic filtering),
// so each BEV pixel is close to the mean of the image area it covers.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/core/hal/intrin.hpp>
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

// One cell at a time, with the arithmetic of SampleBev (which is built on it),
// for callers that sample only some cells (lib/bev/label_builder.h).
class PyramidSampler {
 public:
  explicit PyramidSampler(const RawPyramid& pyramid);
  // acc += the anti-aliased BGR sample at raw (x, y) with a BevSamplingMap
  // footprint (mip level, step_x, step_y, taps); acc must start at zero.
  // The three channels go through one SIMD register (OpenCV's universal
  // intrinsics), each lane with the scalar formula's operations in its
  // order: the same bits as channel by channel.
  void Sample(float x, float y, const cv::Vec4f& footprint, float acc[3]) const {
    int l0 = static_cast<int>(footprint[0]);
    float frac = footprint[0] - l0;
    if (l0 >= top_) {
      l0 = top_;
      frac = 0.f;
    }
    const int taps = static_cast<int>(footprint[3]);
    const float first = -0.5f * (taps - 1);
    const float tap_weight = 1.f / taps;
    cv::v_float32x4 sum(acc[0], acc[1], acc[2], 0.f);
    for (int k = 0; k < taps; ++k) {
      const float tx = x + (first + k) * footprint[1];
      const float ty = y + (first + k) * footprint[2];
      if (frac < 1e-3f) {
        AddBilinear(levels_[l0], tx, ty, tap_weight, &sum);
      } else {
        AddBilinear(levels_[l0], tx, ty, tap_weight * (1.f - frac), &sum);
        AddBilinear(levels_[l0 + 1], tx, ty, tap_weight * frac, &sum);
      }
    }
    float lanes[4];
    cv::v_store(lanes, sum);
    acc[0] = lanes[0];
    acc[1] = lanes[1];
    acc[2] = lanes[2];
  }

 private:
  struct Level {
    const uint8_t* data;
    size_t step;
    int width, height;
    float scale;  // level pixels per level-0 pixel
  };
  // The B, G, R of the pixel at p and of the one after it, as floats (lane 3
  // unused). Reads p[0..5] only: the second pixel's bytes come from p + 2,
  // moved down a lane, so the image's very last pixel is never overrun.
  // Copied to aligned words first: v_load_expand_q reads an int through the
  // pointer, and a pixel is rarely 4-byte aligned.
  static void LoadPair(const uint8_t* p, cv::v_float32x4* left, cv::v_float32x4* right) {
    alignas(4) uint8_t first[4], second[4];
    std::memcpy(first, p, 4);
    std::memcpy(second, p + 2, 4);
    *left = cv::v_cvt_f32(cv::v_reinterpret_as_s32(cv::v_load_expand_q(first)));
    *right =
        cv::v_rotate_right<1>(cv::v_cvt_f32(cv::v_reinterpret_as_s32(cv::v_load_expand_q(second))));
  }
  // Bilinear read of level l at level-0 position (x, y), pixel centres at integers.
  static void AddBilinear(const Level& l, float x, float y, float weight, cv::v_float32x4* acc) {
    float lx = (x + 0.5f) * l.scale - 0.5f, ly = (y + 0.5f) * l.scale - 0.5f;
    lx = std::clamp(lx, 0.f, static_cast<float>(l.width - 1));
    ly = std::clamp(ly, 0.f, static_cast<float>(l.height - 1));
    const int x0 = std::min(static_cast<int>(lx), l.width - 2);
    const int y0 = std::min(static_cast<int>(ly), l.height - 2);
    const float ax = lx - x0, ay = ly - y0;
    const uint8_t* p0 = l.data + y0 * l.step + 3 * static_cast<size_t>(x0);
    const float w00 = (1 - ax) * (1 - ay) * weight, w01 = ax * (1 - ay) * weight;
    const float w10 = (1 - ax) * ay * weight, w11 = ax * ay * weight;
    cv::v_float32x4 q00, q01, q10, q11;
    LoadPair(p0, &q00, &q01);
    LoadPair(p0 + l.step, &q10, &q11);
    *acc += cv::v_setall_f32(w00) * q00 + cv::v_setall_f32(w01) * q01 +
            cv::v_setall_f32(w10) * q10 + cv::v_setall_f32(w11) * q11;
  }
  std::vector<Level> levels_;
  int top_ = 0;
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
