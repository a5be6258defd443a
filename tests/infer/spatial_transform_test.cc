#include "infer/spatial_transform.h"

#include <gtest/gtest.h>

#include <iostream>
#include <opencv2/dnn.hpp>
#include <random>
#include <vector>

#include "infer/torch_fixtures.h"

namespace bipm {
namespace {

constexpr std::array<float, 9> kIdentity = {1, 0, 0, 0, 1, 0, 0, 0, 1};

TEST(SpatialTransform, IdentityReproducesInputExactly) {
  std::mt19937 rng(1);
  std::normal_distribution<float> normal;
  const int c = 3, h = 7, w = 9;
  std::vector<float> x(c * h * w), out(x.size());
  for (float& v : x) v = normal(rng);
  SpatialTransformForward(x.data(), 1, c, h, w, kIdentity.data(), kIdentity, h, w, out.data());
  for (size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(out[i], x[i], 1e-6) << i;
}

TEST(SpatialTransform, TranslationByOnePixelAndZeroPadding) {
  // Sampling matrix x_in = x_out + 2/w shifts the image left by one pixel:
  // out(i, j) = in(i, j + 1), and the last column falls outside (zero).
  const int h = 4, w = 5;
  std::vector<float> x(h * w), out(h * w);
  for (int i = 0; i < h * w; ++i) x[i] = static_cast<float>(i + 1);
  const std::array<float, 9> shift = {1, 0, 2.0f / w, 0, 1, 0, 0, 0, 1};
  SpatialTransformForward(x.data(), 1, 1, h, w, kIdentity.data(), shift, h, w, out.data());
  for (int i = 0; i < h; ++i) {
    for (int j = 0; j < w; ++j) {
      const float expected = j + 1 < w ? x[i * w + j + 1] : 0.0f;
      EXPECT_NEAR(out[i * w + j], expected, 1e-5) << i << "," << j;
    }
  }
}

TEST(SpatialTransform, NonPositiveDepthSamplesZeroAndComposesRefWithPert) {
  const int h = 3, w = 3;
  std::vector<float> x(h * w, 1.0f), out(h * w);
  // ref * pert = -I: every point has depth -1, so everything is zero.
  const std::array<float, 9> minus = {-1, 0, 0, 0, -1, 0, 0, 0, -1};
  SpatialTransformForward(x.data(), 1, 1, h, w, kIdentity.data(), minus, h, w, out.data());
  for (float v : out) EXPECT_EQ(v, 0.0f);
  // ref = -I and pert = -I compose to the identity.
  SpatialTransformForward(x.data(), 1, 1, h, w, minus.data(), minus, h, w, out.data());
  for (float v : out) EXPECT_NEAR(v, 1.0f, 1e-6);
}

TEST(SpatialTransform, MatchesPyTorchThroughOpenCvDnn) {
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  RegisterDnnLayers();
  for (int k = 0; k < 4; ++k) {
    SCOPED_TRACE(k);
    const std::string base = (dir / ("st_case" + std::to_string(k))).string();
    cv::dnn::Net net = cv::dnn::readNetFromONNX(base + ".onnx");
    net.setInput(cv::dnn::readTensorFromONNX(base + "_x.pb"), "x");
    net.setInput(cv::dnn::readTensorFromONNX(base + "_pert.pb"), "pert");
    const cv::Mat out = net.forward();
    const cv::Mat expected = cv::dnn::readTensorFromONNX(base + "_out.pb");
    ASSERT_EQ(out.dims, 4);
    for (int d = 0; d < 4; ++d) EXPECT_EQ(out.size[d], expected.size[d]);
    const double diff = testing::MaxAbsDiff(out, expected);
    std::cout << "SpatialTransform case " << k << ": max |C++ - PyTorch| = " << diff << "\n";
    EXPECT_LE(diff, 1e-4);
    EXPECT_GT(cv::norm(expected.reshape(1, 1), cv::NORM_INF), 0.1);  // not all padding
  }
}

}  // namespace
}  // namespace bipm
