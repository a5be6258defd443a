#include "bev/sampler.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace bipm {
namespace {

cv::Mat HalveBox(const cv::Mat& src) {
  const int w = (src.cols + 1) / 2, h = (src.rows + 1) / 2;
  cv::Mat dst(h, w, CV_8UC3);
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 16), [&](const tbb::blocked_range<int>& range) {
    for (int r = range.begin(); r < range.end(); ++r) {
      const uint8_t* a = src.ptr<uint8_t>(2 * r);
      const uint8_t* b = src.ptr<uint8_t>(std::min(2 * r + 1, src.rows - 1));
      uint8_t* out = dst.ptr<uint8_t>(r);
      const int full = src.cols / 2;
      for (int c = 0; c < full; ++c) {
        const int i = 6 * c;
        for (int ch = 0; ch < 3; ++ch) {
          out[3 * c + ch] = static_cast<uint8_t>(
              (a[i + ch] + a[i + 3 + ch] + b[i + ch] + b[i + 3 + ch] + 2) >> 2);
        }
      }
      if (w > full) {  // odd width: replicate the last column
        const int i = 6 * full;
        for (int ch = 0; ch < 3; ++ch) {
          out[3 * full + ch] = static_cast<uint8_t>((2 * a[i + ch] + 2 * b[i + ch] + 2) >> 2);
        }
      }
    }
  });
  return dst;
}

}  // namespace

PyramidSampler::PyramidSampler(const RawPyramid& pyramid) {
  BIPM_CHECK(pyramid.levels() > 0, "sample BEV: empty pyramid");
  levels_.resize(pyramid.levels());
  for (int k = 0; k < pyramid.levels(); ++k) {
    const cv::Mat& m = pyramid.level(k);
    levels_[k] = {m.ptr<uint8_t>(0), m.step[0], m.cols, m.rows, std::ldexp(1.f, -k)};
  }
  top_ = pyramid.levels() - 1;
}

RawPyramid::RawPyramid(const cv::Mat& raw_bgr, int levels) {
  BIPM_CHECK(raw_bgr.type() == CV_8UC3, "raw pyramid: need an 8-bit BGR image, got type ",
             raw_bgr.type());
  BIPM_CHECK(raw_bgr.cols >= 2 && raw_bgr.rows >= 2, "raw pyramid: image smaller than 2x2");
  BIPM_CHECK(levels >= 1 && levels <= 16, "raw pyramid: levels must be in [1, 16]");
  levels_.push_back(raw_bgr);
  while (static_cast<int>(levels_.size()) < levels && levels_.back().cols >= 4 &&
         levels_.back().rows >= 4) {
    levels_.push_back(HalveBox(levels_.back()));
  }
}

void SampleBev(const RawPyramid& pyramid, const BevSamplingMap& map, cv::Mat* bev,
               const SampleOptions& options) {
  BIPM_CHECK(pyramid.levels() > 0, "sample BEV: empty pyramid");
  BIPM_CHECK(pyramid.width() == map.image_width && pyramid.height() == map.image_height,
             "sample BEV: image is ", pyramid.width(), "x", pyramid.height(),
             " but the map was built for ", map.image_width, "x", map.image_height);
  BIPM_CHECK(options.output_depth == CV_8U || options.output_depth == CV_32F,
             "sample BEV: output depth must be CV_8U or CV_32F");
  const PyramidSampler sampler(pyramid);
  const bool to_float = options.output_depth == CV_32F;
  bev->create(map.rows, map.cols, to_float ? CV_32FC3 : CV_8UC3);
  tbb::parallel_for(
      tbb::blocked_range<int>(0, map.rows, 4), [&](const tbb::blocked_range<int>& range) {
        for (int r = range.begin(); r < range.end(); ++r) {
          const float* px = map.raw_x.ptr<float>(r);
          const float* py = map.raw_y.ptr<float>(r);
          const uint8_t* valid = map.valid.ptr<uint8_t>(r);
          const cv::Vec4f* footprint = map.footprint.ptr<cv::Vec4f>(r);
          uint8_t* out8 = to_float ? nullptr : bev->ptr<uint8_t>(r);
          float* out32 = to_float ? bev->ptr<float>(r) : nullptr;
          for (int c = 0; c < map.cols; ++c) {
            float acc[3] = {0.f, 0.f, 0.f};
            if (!valid[c]) {
              acc[0] = acc[1] = acc[2] = options.fill;
            } else {
              sampler.Sample(px[c], py[c], footprint[c], acc);
            }
            if (to_float) {
              out32[3 * c] = acc[0];
              out32[3 * c + 1] = acc[1];
              out32[3 * c + 2] = acc[2];
            } else {
              for (int ch = 0; ch < 3; ++ch) {
                out8[3 * c + ch] = static_cast<uint8_t>(std::clamp(acc[ch] + 0.5f, 0.f, 255.f));
              }
            }
          }
        }
      });
}

cv::Mat SampleBev(const cv::Mat& raw_bgr, const BevSamplingMap& map, cv::Mat* mask,
                  const SampleOptions& options) {
  const RawPyramid pyramid(raw_bgr, map.levels_needed);
  cv::Mat bev;
  SampleBev(pyramid, map, &bev, options);
  if (mask) map.valid.copyTo(*mask);
  return bev;
}

}  // namespace bipm
