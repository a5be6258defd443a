#include "infer/generator.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>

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
  other.bev_from_front[2] += 5.0;
  EXPECT_THROW(gen.ValidateAgainst(other), Error);
  EXPECT_THROW(gen.Run(cv::Mat(8, 8, CV_8UC3)), Error);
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
