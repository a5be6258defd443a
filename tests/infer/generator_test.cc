#include "infer/generator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>
#include <vector>

#include "core/error.h"
#include "infer/torch_fixtures.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(BevGenerator, RandomGeneratorMatchesPyTorch) {
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  BevGenerator gen = BevGenerator::Load(dir / "gen_random.onnx");
  const cv::Mat in = cv::dnn::readTensorFromONNX((dir / "gen_random_in.pb").string());
  const cv::Mat expected = cv::dnn::readTensorFromONNX((dir / "gen_random_out.pb").string());
  const double diff = testing::MaxAbsDiff(gen.RunBlob(in), expected);
  std::cout << "random generator: max |C++ - PyTorch| = " << diff << "\n";
  EXPECT_LE(diff, 1e-4);
}

TEST(BevGenerator, TrainedGeneratorMatchesPyTorchAndValidates) {
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  BevGenerator gen = BevGenerator::Load(dir / "trained.onnx");
  const GeneratorDatasetSpec spec = ReadGeneratorDatasetSpec(dir / "dataset" / "dataset.yaml");
  EXPECT_NO_THROW(gen.ValidateAgainst(spec));
  EXPECT_EQ(gen.spec().output_rows, spec.bev_rows);
  const cv::Mat in = cv::dnn::readTensorFromONNX((dir / "trained_in.pb").string());
  const cv::Mat expected = cv::dnn::readTensorFromONNX((dir / "trained_out.pb").string());
  const double diff = testing::MaxAbsDiff(gen.RunBlob(in), expected);
  std::cout << "trained generator: max |C++ - PyTorch| = " << diff << "\n";
  EXPECT_LE(diff, 1e-4);

  // Run() on the 8-bit image equals the float path up to 8-bit rounding.
  const cv::Mat front = cv::imread((dir / "dataset" / "test_A" / "000000.png").string());
  ASSERT_FALSE(front.empty());
  const cv::Mat bev = gen.Run(front);
  ASSERT_EQ(bev.type(), CV_8UC3);
  ASSERT_EQ(bev.rows, spec.bev_rows);
  ASSERT_EQ(bev.cols, spec.bev_cols);
  for (int r = 0; r < bev.rows; r += 7) {
    for (int c = 0; c < bev.cols; c += 5) {
      for (int ch = 0; ch < 3; ++ch) {
        const float v = expected.at<float>(std::vector<int>{0, ch, r, c}.data());
        EXPECT_NEAR(bev.at<cv::Vec3b>(r, c)[ch], (v + 1.0f) * 127.5f, 1.0f);
      }
    }
  }

  // A dataset with another BEV size or homography is refused.
  GeneratorDatasetSpec other = spec;
  other.bev_rows += 16;
  EXPECT_THROW(gen.ValidateAgainst(other), Error);
  other = spec;
  other.bev_from_front[2] += 5.0;  // the grid 5 BEV px to the side
  EXPECT_THROW(gen.ValidateAgainst(other), Error);
  other = spec;
  other.bev_from_front[7] *= 1.5;  // the horizon term
  try {
    gen.ValidateAgainst(other);
    ADD_FAILURE() << "a 1.5x horizon term was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("BEV px apart"), std::string::npos) << e.what();
  }
  EXPECT_THROW(gen.Run(cv::Mat(8, 8, CV_8UC3)), Error);
}

// A typical IPM homography: the road trapezoid of a 256x128 front image onto
// a 64x128 BEV grid.
std::array<double, 9> IpmHomography() {
  const std::vector<cv::Point2f> front = {{100, 40}, {156, 40}, {250, 127}, {6, 127}};
  const std::vector<cv::Point2f> bev = {{0, 0}, {63, 0}, {63, 127}, {0, 127}};
  const cv::Mat h = cv::getPerspectiveTransform(front, bev);
  std::array<double, 9> out{};
  for (int i = 0; i < 9; ++i) out[i] = h.at<double>(i / 3, i % 3);
  return out;
}

// The same measure from OpenCV's perspectiveTransform: the five grid points
// into the front image through inv(a), back through b, and the other way.
double OpenCvReprojection(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  const cv::Matx33d ha(a.data()), hb(b.data());
  const std::vector<cv::Point2d> grid = {{0, 0}, {63, 0}, {0, 127}, {63, 127}, {31.5, 63.5}};
  double worst = 0;
  for (const auto& [from, to] : {std::pair(ha, hb), std::pair(hb, ha)}) {
    std::vector<cv::Point2d> front, back;
    cv::perspectiveTransform(grid, front, cv::Matx33d(from.inv()));
    cv::perspectiveTransform(front, back, to);
    for (size_t k = 0; k < grid.size(); ++k) worst = std::max(worst, cv::norm(back[k] - grid[k]));
  }
  return worst;
}

TEST(HomographyReprojection, MeasuresGridMotionOfEveryEntryInPixels) {
  const std::array<double, 9> h = IpmHomography();
  EXPECT_NEAR(HomographyReprojectionError(h, h, 64, 128), 0.0, 1e-9);
  std::array<double, 9> scaled = h;
  for (double& v : scaled) v *= -2.5;  // the same homography up to scale
  EXPECT_NEAR(HomographyReprojectionError(h, scaled, 64, 128), 0.0, 1e-9);
  for (int k = 0; k < 9; ++k) {
    // Grow a perturbation of entry k until the grid moves by more than 1 px
    // (OpenCV's measure); the check must then refuse, and accept a twentieth.
    double largest = 0;
    for (double v : h) largest = std::max(largest, std::abs(v));
    const double step = std::max(std::abs(h[k]), 1e-4 * largest);  // entries that are ~0 too
    double eps = 1e-9;
    std::array<double, 9> moved = h;
    for (; eps < 10; eps *= 1.5) {
      moved = h;
      moved[k] += eps * step;
      if (OpenCvReprojection(h, moved) > 1.0) break;
    }
    ASSERT_LT(eps, 10) << "entry " << k;
    const double error = HomographyReprojectionError(h, moved, 64, 128);
    EXPECT_NEAR(error, OpenCvReprojection(h, moved), 1e-6 * error) << "entry " << k;
    EXPECT_GT(error, kMaxHomographyErrorPx) << "entry " << k;
    std::array<double, 9> slight = h;
    slight[k] += eps * step / 20;
    EXPECT_LT(HomographyReprojectionError(h, slight, 64, 128), kMaxHomographyErrorPx)
        << "entry " << k;
  }
  // The case a normalised-matrix comparison let through: the horizon term
  // h21 scaled by 1.5 barely changes the matrix norm but moves the grid.
  std::array<double, 9> horizon = h;
  horizon[7] *= 1.5;
  EXPECT_GT(HomographyReprojectionError(h, horizon, 64, 128), 10.0);
  std::array<double, 9> singular{};
  EXPECT_TRUE(std::isinf(HomographyReprojectionError(h, singular, 64, 128)));
}

TEST(BevGenerator, BadFilesAreReported) {
  testing::TempDir tmp;
  EXPECT_THROW(BevGenerator::Load(tmp.path() / "missing.onnx"), Error);
  std::ofstream(tmp.path() / "dataset.yaml") << "front_image: {width: 64}\n";
  EXPECT_THROW(ReadGeneratorDatasetSpec(tmp.path() / "dataset.yaml"), InputError);
  std::ofstream(tmp.path() / "d2.yaml")
      << "front_image: {width: 64, height: 64}\nbev: {rows: 64, cols: 32, x_min: 3, x_max: 19, "
         "y_min: -4, y_max: 4, resolution: 0.25}\nbev_from_front: [1, 2, 3]\n";
  EXPECT_THROW(ReadGeneratorDatasetSpec(tmp.path() / "d2.yaml"), InputError);
  std::ofstream(tmp.path() / "m.onnx") << "not onnx";
  std::ofstream(tmp.path() / "m.onnx.yaml")
      << "format_version: 1\ninput: {width: 64, height: 64, channels: 3}\n"
         "output: {cols: 32, rows: 64, channels: 3}\nbev_from_front: [1,0,0,0,1,0,0,0,1]\n";
  EXPECT_THROW(BevGenerator::Load(tmp.path() / "m.onnx"), Error);
}

}  // namespace
}  // namespace bipm
