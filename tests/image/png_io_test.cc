// PNG encoding and atomic writing of OpenCV images (lib/image/png_io.h).
#include "image/png_io.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(Png, MatEncoderRoundTripsOpenCvTypesAndRefusesOthers) {
  testing::TempDir dir;
  cv::Mat mosaic(6, 10, CV_8UC1), colour(6, 10, CV_8UC3), wide(6, 10, CV_16UC1);
  cv::randu(mosaic, 0, 256);
  cv::randu(colour, 0, 256);
  cv::randu(wide, 0, 65536);
  WritePngAtomic(dir.path() / "m.png", mosaic);
  EXPECT_EQ(cv::norm(cv::imread((dir.path() / "m.png").string(), cv::IMREAD_UNCHANGED), mosaic,
                     cv::NORM_INF),
            0);
  for (const cv::Mat& image : {colour, wide}) {
    EXPECT_EQ(cv::norm(cv::imdecode(EncodePng(image), cv::IMREAD_UNCHANGED), image, cv::NORM_INF),
              0);
  }
  EXPECT_THROW(EncodePng(cv::Mat(4, 4, CV_32FC1, cv::Scalar(0))), Error);
  EXPECT_THROW(EncodePng(cv::Mat()), Error);
}

}  // namespace
}  // namespace bipm
