#include "bev/sampler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "bev/bev_test_util.h"
#include "bev/homography.h"
#include "core/error.h"

namespace bipm {
namespace {

using testing::MakeTestCamera;

cv::Mat Grey(const cv::Mat& bgr) {
  cv::Mat grey, f;
  cv::extractChannel(bgr, grey, 0);
  grey.convertTo(f, CV_32F);
  return f;
}

TEST(RawPyramid, BoxAveragesWithOddSizes) {
  cv::Mat image(5, 7, CV_8UC3);
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 7; ++c) image.at<cv::Vec3b>(r, c) = cv::Vec3b(r * 40, c * 30, 100);
  const RawPyramid pyramid(image, 3);
  ASSERT_EQ(pyramid.levels(), 2);  // 7x5 -> 4x3; a 2x2 level would follow only from >= 4x4
  EXPECT_EQ(pyramid.level(1).cols, 4);
  EXPECT_EQ(pyramid.level(1).rows, 3);
  // (0, 0): mean of rows 0-1, cols 0-1.
  EXPECT_EQ(pyramid.level(1).at<cv::Vec3b>(0, 0), cv::Vec3b(20, 15, 100));
  // Last column replicates column 6; last row replicates row 4.
  EXPECT_EQ(pyramid.level(1).at<cv::Vec3b>(2, 3), cv::Vec3b(160, 180, 100));
  EXPECT_EQ(pyramid.level(0).data, image.data);  // shared, not copied
}

TEST(Sampler, ConstantImageGivesConstantBev) {
  const auto camera = MakeTestCamera(testing::TestBarrel());
  BevMapper mapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid());
  const BevSamplingMap map = mapper.Map();
  const cv::Mat raw(240, 320, CV_8UC3, cv::Scalar(10, 120, 250));
  cv::Mat mask;
  const cv::Mat bev = SampleBev(raw, map, &mask);
  ASSERT_EQ(bev.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(mask, map.valid, cv::NORM_INF), 0.0);
  for (int r = 0; r < bev.rows; ++r) {
    for (int c = 0; c < bev.cols; ++c) {
      const cv::Vec3b expected =
          map.valid.at<uint8_t>(r, c) ? cv::Vec3b(10, 120, 250) : cv::Vec3b(0, 0, 0);
      ASSERT_EQ(bev.at<cv::Vec3b>(r, c), expected) << r << "," << c;
    }
  }
}

TEST(Sampler, LinearRampIsReproducedExactly) {
  // Bilinear interpolation, box mips and symmetric taps all preserve a linear
  // function, so the IPM of a ramp is the ramp at each cell's raw position.
  const auto camera = MakeTestCamera();
  cv::Mat raw(240, 320, CV_8UC3);
  for (int r = 0; r < 240; ++r)
    for (int c = 0; c < 320; ++c)
      raw.at<cv::Vec3b>(r, c) =
          cv::Vec3b(static_cast<uint8_t>(c * 0.75), static_cast<uint8_t>(r), 7);
  for (const bool anti_alias : {false, true}) {
    BevMapOptions options;
    options.anti_alias = anti_alias;
    BevMapper mapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid(), cv::Mat(),
                     options);
    const BevSamplingMap map = mapper.Map();
    const RawPyramid pyramid(raw, map.levels_needed);
    SampleOptions float_out;
    float_out.output_depth = CV_32F;
    cv::Mat bev;
    SampleBev(pyramid, map, &bev, float_out);
    ASSERT_EQ(bev.type(), CV_32FC3);
    int checked = 0;
    for (int r = 0; r < bev.rows; ++r) {
      for (int c = 0; c < bev.cols; ++c) {
        if (!map.valid.at<uint8_t>(r, c)) continue;
        const float x = map.raw_x.at<float>(r, c), y = map.raw_y.at<float>(r, c);
        // Away from the borders, where clamping and replication bend the ramp;
        // the 8-bit ramp has steps of up to 1 grey level.
        if (x < 40 || y < 40 || x > 280 || y > 200) continue;
        const cv::Vec3f v = bev.at<cv::Vec3f>(r, c);
        EXPECT_NEAR(v[1], y, 1.0) << anti_alias << " " << r << "," << c;
        EXPECT_NEAR(v[0], 0.75 * x, 1.0) << anti_alias << " " << r << "," << c;
        EXPECT_NEAR(v[2], 7.f, 1e-4);
        ++checked;
      }
    }
    EXPECT_GT(checked, 500);
  }
}

TEST(Sampler, AntiAliasingAveragesFineDetail) {
  // A one-pixel checkerboard: a cell that covers many pixels should be grey.
  const auto camera = MakeTestCamera();
  cv::Mat raw(240, 320, CV_8UC3);
  for (int r = 0; r < 240; ++r)
    for (int c = 0; c < 320; ++c) raw.at<cv::Vec3b>(r, c) = cv::Vec3b::all(((r + c) % 2) ? 255 : 0);
  BevMapOptions point_options;
  point_options.anti_alias = false;
  BevMapper aa(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid());
  BevMapper point(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid(), cv::Mat(),
                  point_options);
  const BevSamplingMap aa_map = aa.Map(), point_map = point.Map();
  const cv::Mat aa_bev = Grey(SampleBev(raw, aa_map)), point_bev = Grey(SampleBev(raw, point_map));
  double aa_sq = 0, point_sq = 0;
  int n = 0;
  for (int r = 0; r < aa_bev.rows; ++r) {
    for (int c = 0; c < aa_bev.cols; ++c) {
      if (!aa_map.valid.at<uint8_t>(r, c) || aa_map.density.at<float>(r, c) < 3.0f) continue;
      aa_sq += std::pow(aa_bev.at<float>(r, c) - 127.5, 2);
      point_sq += std::pow(point_bev.at<float>(r, c) - 127.5, 2);
      ++n;
    }
  }
  ASSERT_GT(n, 100);
  // Measured: point sampling 127 (pure aliasing), anti-aliased 9.9 with the
  // default mip_bias -0.5 (2.5 with bias 0, 16.9 with -0.79).
  const double aa_rms = std::sqrt(aa_sq / n), point_rms = std::sqrt(point_sq / n);
  RecordProperty("aa_rms", std::to_string(aa_rms));
  RecordProperty("point_rms", std::to_string(point_rms));
  EXPECT_LT(aa_rms, 12.0);
  EXPECT_GT(point_rms, 40.0);
}

// Undistort-then-warp with OpenCV, the two-interpolation baseline.
cv::Mat UndistortThenWarp(const CameraModel& camera, const cv::Mat& raw, const Eigen::Matrix3d& h,
                          const BevGrid& grid) {
  const cv::Mat undistorted = camera.Undistort(raw);
  cv::Matx33d hm;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) hm(i, j) = h(i, j);
  cv::Mat bev;
  cv::warpPerspective(undistorted, bev, hm, cv::Size(grid.cols(), grid.rows()),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  return bev;
}

double GradientEnergy(const cv::Mat& grey, const cv::Mat& mask) {
  double sum = 0;
  int n = 0;
  for (int r = 0; r + 1 < grey.rows; ++r) {
    for (int c = 0; c + 1 < grey.cols; ++c) {
      if (!mask.at<uint8_t>(r, c) || !mask.at<uint8_t>(r + 1, c) || !mask.at<uint8_t>(r, c + 1))
        continue;
      sum += std::pow(grey.at<float>(r, c + 1) - grey.at<float>(r, c), 2) +
             std::pow(grey.at<float>(r + 1, c) - grey.at<float>(r, c), 2);
      ++n;
    }
  }
  return n ? sum / n : 0;
}

TEST(Sampler, RenderedRoadMatchesGroundTruthAndBeatsUndistortThenWarp) {
  const auto camera = MakeTestCamera(testing::TestBarrel());
  const auto lut_camera = testing::MakeLutCamera(*camera);
  const RoadPlane plane = testing::TestPlane();
  BevGrid grid = testing::TestGrid();
  grid.resolution = 0.0625;  // 256 x 128: fine cells so the far field is magnified
  const cv::Mat raw = testing::RenderRoad(*camera, Pose::Identity(), plane, 3);
  const cv::Mat truth = testing::RenderGroundTruthBev(grid, 6);
  BevMapper mapper(lut_camera, Pose::Identity(), plane, grid);
  const BevSamplingMap map = mapper.Map();
  const cv::Mat composed = Grey(SampleBev(raw, map));
  const cv::Mat two_step = Grey(UndistortThenWarp(*lut_camera, raw, map.image_from_bev, grid));

  cv::Mat dense = (map.density >= 1.0f) & map.valid;
  cv::Mat sparse = (map.density < 1.0f) & map.valid;
  // Keep off the cells whose two-step sample touches the undistorted border.
  cv::Mat both = map.valid.clone();
  for (int r = 0; r < both.rows; ++r)
    for (int c = 0; c < both.cols; ++c) {
      const Eigen::Vector3d q = map.image_from_bev * Eigen::Vector3d(c, r, 1);
      const double u = q.x() / q.z(), v = q.y() / q.z();
      if (u < 2 || v < 2 || u > 317 || v > 237) both.at<uint8_t>(r, c) = 0;
    }
  dense &= both;
  sparse &= both;
  ASSERT_GT(cv::countNonZero(dense), 1000);
  ASSERT_GT(cv::countNonZero(sparse), 1000);
  const double psnr_dense = testing::MaskedPsnr(composed, truth, dense);
  const double psnr_sparse = testing::MaskedPsnr(composed, truth, sparse);
  const double psnr_two_step_sparse = testing::MaskedPsnr(two_step, truth, sparse);
  const double psnr_agreement = testing::MaskedPsnr(composed, two_step, both);
  const double sharp_composed = GradientEnergy(composed, sparse);
  const double sharp_two_step = GradientEnergy(two_step, sparse);
  const double sharp_truth = GradientEnergy(truth, sparse);
  // The same comparison with point sampling isolates the one-interpolation gain.
  BevMapOptions point_options;
  point_options.anti_alias = false;
  BevMapper point_mapper(lut_camera, Pose::Identity(), plane, grid, cv::Mat(), point_options);
  const cv::Mat point = Grey(SampleBev(raw, point_mapper.Map()));
  const double sharp_point = GradientEnergy(point, sparse);
  const double psnr_point_sparse = testing::MaskedPsnr(point, truth, sparse);
  const double psnr_point_dense = testing::MaskedPsnr(point, truth, dense);
  const double psnr_two_step_dense = testing::MaskedPsnr(two_step, truth, dense);
  std::printf(
      "point sampling: PSNR %.2f dB dense, %.2f dB sparse, gradient energy %.1f; "
      "undistort+warp dense %.2f dB\n",
      psnr_point_dense, psnr_point_sparse, sharp_point, psnr_two_step_dense);
  std::printf(
      "IPM vs GT: PSNR %.2f dB where density >= 1, %.2f dB where < 1 (undistort+warp %.2f)\n"
      "composed vs undistort+warp: PSNR %.2f dB; gradient energy where density < 1: "
      "composed %.1f, undistort+warp %.1f, truth %.1f\n",
      psnr_dense, psnr_sparse, psnr_two_step_sparse, psnr_agreement, sharp_composed, sharp_two_step,
      sharp_truth);
  RecordProperty("psnr_dense", std::to_string(psnr_dense));
  // Thresholds from measurement, see docs/ipm.md.
  EXPECT_GT(psnr_dense, 30.0);
  EXPECT_GT(psnr_agreement, 30.0);
  EXPECT_GT(psnr_sparse, psnr_two_step_sparse);
  EXPECT_GT(sharp_composed, 1.1 * sharp_two_step);
}

TEST(Sampler, RejectsMismatchedImage) {
  const auto camera = MakeTestCamera();
  BevMapper mapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid());
  const BevSamplingMap map = mapper.Map();
  EXPECT_THROW(SampleBev(cv::Mat(100, 100, CV_8UC3, cv::Scalar::all(0)), map), Error);
  EXPECT_THROW(SampleBev(cv::Mat(240, 320, CV_8UC1, cv::Scalar::all(0)), map), Error);
}

}  // namespace
}  // namespace bipm
