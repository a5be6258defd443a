// core/png.h against an independent decoder (OpenCV's libpng): every shape
// the toolchain writes decodes to the exact samples that went in.
#include "core/png.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace bipm {
namespace {

// Random noise, a smooth gradient and flat blocks: rows where None, Sub and
// Up each win, so every filter path is decoded.
cv::Mat TestImage(int rows, int cols, int type, uint64_t seed) {
  cv::Mat image(rows, cols, type);
  cv::RNG rng(seed);
  const double top = CV_MAT_DEPTH(type) == CV_16U ? 65535 : 255;
  cv::Mat noise(rows, cols, type);
  rng.fill(noise, cv::RNG::UNIFORM, 0, top + 1);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      for (int k = 0; k < image.channels(); ++k) {
        double value;
        if (r % 3 == 0) {
          value = CV_MAT_DEPTH(type) == CV_16U ? noise.ptr<uint16_t>(r)[c * image.channels() + k]
                                               : noise.ptr<uint8_t>(r)[c * image.channels() + k];
        } else if (r % 3 == 1) {
          value = std::fmod(37.0 * c + 11.0 * k + r, top + 1);
        } else {
          value = (c / 8 + k) % 2 ? top : 0;
        }
        if (CV_MAT_DEPTH(type) == CV_16U) {
          image.ptr<uint16_t>(r)[c * image.channels() + k] = static_cast<uint16_t>(value);
        } else {
          image.ptr<uint8_t>(r)[c * image.channels() + k] = static_cast<uint8_t>(value);
        }
      }
    }
  }
  return image;
}

PngImage View(const cv::Mat& image, bool bgr_order) {
  PngImage png;
  png.pixels = image.data;
  png.width = image.cols;
  png.height = image.rows;
  png.channels = image.channels();
  png.bit_depth = image.depth() == CV_16U ? 16 : 8;
  png.row_stride = image.step[0];
  png.bgr_order = bgr_order;
  return png;
}

bool SameSamples(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(Png, EveryChannelCountAndDepthDecodesExactly) {
  for (int depth : {CV_8U, CV_16U}) {
    for (int channels = 1; channels <= 4; ++channels) {
      const cv::Mat image = TestImage(37, 53, CV_MAKETYPE(depth, channels), 7 + channels);
      // OpenCV decodes colour into B, G, R(, A), so the encoder is told the
      // samples are in that order.
      const std::vector<uint8_t> bytes = EncodePng(View(image, true));
      const cv::Mat decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
      if (channels == 2) {
        // OpenCV has no grey+alpha: it returns B, G, R, A with B = G = R.
        ASSERT_EQ(decoded.channels(), 4);
        std::vector<cv::Mat> in, out;
        cv::split(image, in);
        cv::split(decoded, out);
        EXPECT_TRUE(SameSamples(out[0], in[0]) && SameSamples(out[2], in[0]));
        EXPECT_TRUE(SameSamples(out[3], in[1])) << "alpha";
      } else {
        EXPECT_TRUE(SameSamples(decoded, image)) << "depth " << depth << ", " << channels << " ch";
      }
    }
  }
}

TEST(Png, RgbOrderRowStrideAndTinyImages) {
  // A view into a larger image (row stride > row size).
  const cv::Mat big = TestImage(40, 60, CV_8UC3, 3);
  const cv::Mat roi = big(cv::Rect(5, 7, 31, 19));
  cv::Mat rgb;
  cv::cvtColor(roi, rgb, cv::COLOR_BGR2RGB);
  // Samples given as R, G, B: decoded BGR equals the ROI.
  const cv::Mat decoded = cv::imdecode(EncodePng(View(rgb, false)), cv::IMREAD_UNCHANGED);
  EXPECT_TRUE(SameSamples(decoded, roi));
  EXPECT_TRUE(SameSamples(cv::imdecode(EncodePng(View(roi, true)), cv::IMREAD_UNCHANGED), roi));
  for (cv::Size size : {cv::Size(1, 1), cv::Size(1, 9), cv::Size(9, 1)}) {
    const cv::Mat tiny = TestImage(size.height, size.width, CV_16UC1, 5);
    EXPECT_TRUE(SameSamples(cv::imdecode(EncodePng(View(tiny, true)), cv::IMREAD_UNCHANGED), tiny));
  }
}

TEST(Png, SameSamplesSameBytesAndStructureCompresses) {
  const cv::Mat image = TestImage(64, 64, CV_8UC3, 11);
  EXPECT_EQ(EncodePng(View(image, true)), EncodePng(View(image.clone(), true)));
  // A flat image compresses to a small fraction of its raw size.
  const cv::Mat flat(256, 512, CV_8UC3, cv::Scalar(10, 200, 30));
  EXPECT_LT(EncodePng(View(flat, true)).size(), flat.total() * 3 / 100);
}

TEST(Png, RefusesShapesPngCannotHold) {
  const cv::Mat image(4, 4, CV_8UC1, cv::Scalar(0));
  PngImage png = View(image, false);
  png.bit_depth = 12;
  EXPECT_THROW(EncodePng(png), Error);
  png = View(image, false);
  png.channels = 5;
  EXPECT_THROW(EncodePng(png), Error);
  png = View(image, false);
  png.width = 0;
  EXPECT_THROW(EncodePng(png), Error);
  png = View(image, false);
  png.row_stride = 2;
  EXPECT_THROW(EncodePng(png), Error);
}

}  // namespace
}  // namespace bipm
