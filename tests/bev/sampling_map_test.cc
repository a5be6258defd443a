#include "bev/sampling_map.h"

#include <gtest/gtest.h>

#include <cmath>

#include "bev/bev_test_util.h"
#include "bev/homography.h"
#include "core/error.h"

namespace bipm {
namespace {

using testing::MakeTestCamera;

// Analytic Jacobian of the pinhole map p = pi(H (u, v, 1)).
double AnalyticDensity(const Eigen::Matrix3d& h, double u, double v) {
  const Eigen::Vector3d q = h * Eigen::Vector3d(u, v, 1);
  const Eigen::Vector2d p = q.head<2>() / q.z();
  const Eigen::Vector2d du = (h.col(0).head<2>() - p * h(2, 0)) / q.z();
  const Eigen::Vector2d dv = (h.col(1).head<2>() - p * h(2, 1)) / q.z();
  return std::sqrt(std::abs(du.x() * dv.y() - du.y() * dv.x()));
}

TEST(SamplingMap, PinholePositionsDensityAndMaskAreAnalytic) {
  const auto camera = MakeTestCamera();
  const RoadPlane plane = testing::TestPlane();
  const BevGrid grid = testing::TestGrid();
  cv::Mat ego = cv::Mat::zeros(240, 320, CV_8UC1);
  ego.rowRange(225, 240).setTo(255);  // bonnet
  BevMapper mapper(camera, Pose::Identity(), plane, grid, ego);
  const BevSamplingMap map = mapper.Map();
  ASSERT_EQ(map.rows, grid.rows());
  ASSERT_EQ(map.cols, grid.cols());
  const Eigen::Matrix3d h = ImageFromBev(*camera, Pose::Identity(), plane, grid);
  EXPECT_LT((map.image_from_bev - h).norm(), 1e-12);
  int expected_valid = 0, checked_density = 0;
  double max_density = 0, min_density = 1e9;
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.cols; ++c) {
      const Eigen::Vector3d q = h * Eigen::Vector3d(c, r, 1);
      const Eigen::Vector2d p = q.head<2>() / q.z();
      // Analytic validity: in front, inside [0, w-1] x [0, h-1], off the bonnet.
      const double margin = 1e-3;
      const bool inside = p.x() >= 0 && p.y() >= 0 && p.x() <= 319 && p.y() <= 239;
      const bool clearly_in = p.x() > margin && p.y() > margin && p.x() < 319 - margin &&
                              p.y() < 239 - margin && std::abs(p.y() - 224.5) > margin;
      const bool expected = q.z() > 0.1 && inside && std::lround(p.y()) < 225;
      if (expected) ++expected_valid;
      if (clearly_in || !inside) {
        EXPECT_EQ(map.valid.at<uint8_t>(r, c) != 0, expected) << r << "," << c;
      }
      if (!map.valid.at<uint8_t>(r, c)) {
        EXPECT_EQ(map.density.at<float>(r, c), 0.f);
        EXPECT_EQ(map.raw_x.at<float>(r, c), -1.f);
        continue;
      }
      EXPECT_NEAR(map.raw_x.at<float>(r, c), p.x(), 1e-3);
      EXPECT_NEAR(map.raw_y.at<float>(r, c), p.y(), 1e-3);
      // Interior cells: central differences vs the analytic Jacobian.
      if (r > 0 && c > 0 && r + 1 < map.rows && c + 1 < map.cols &&
          map.valid.at<uint8_t>(r - 1, c) && map.valid.at<uint8_t>(r + 1, c) &&
          map.valid.at<uint8_t>(r, c - 1) && map.valid.at<uint8_t>(r, c + 1)) {
        const double analytic = AnalyticDensity(h, c, r);
        EXPECT_NEAR(map.density.at<float>(r, c), analytic, 2e-3 * analytic + 1e-4);
        max_density = std::max(max_density, analytic);
        min_density = std::min(min_density, analytic);
        ++checked_density;
      }
    }
  }
  EXPECT_NEAR(map.valid_count, expected_valid, 2);
  EXPECT_GT(checked_density, 1000);
  // The test grid spans minification and magnification.
  EXPECT_GT(max_density, 2.0);
  EXPECT_LT(min_density, 0.5);
}

TEST(SamplingMap, DistortedLensMatchesProjectToRaw) {
  const auto opencv = MakeTestCamera(testing::TestBarrel());
  const auto lut = testing::MakeLutCamera(*opencv);
  const RoadPlane plane = testing::TestPlane();
  const BevGrid grid = testing::TestGrid();
  for (const std::shared_ptr<const CameraModel>& camera :
       {std::shared_ptr<const CameraModel>(opencv), std::shared_ptr<const CameraModel>(lut)}) {
    BevMapper mapper(camera, Pose::Identity(), plane, grid);
    const BevSamplingMap map = mapper.Map();
    int checked = 0;
    for (int r = 1; r + 1 < map.rows; r += 3) {
      for (int c = 1; c + 1 < map.cols; c += 3) {
        if (!map.valid.at<uint8_t>(r, c)) continue;
        auto raw_of = [&](double rr, double cc) {
          const Eigen::Vector2d xy = grid.CellCenter(rr, cc);
          const auto raw =
              opencv->ProjectToRaw(plane.VehicleFromRoad() * Eigen::Vector3d(xy.x(), xy.y(), 0));
          EXPECT_TRUE(raw.has_value());
          return raw.value_or(Eigen::Vector2d::Zero());
        };
        const Eigen::Vector2d expected = raw_of(r, c);
        // Tabulating the lens at integer pixels costs a little accuracy.
        EXPECT_NEAR(map.raw_x.at<float>(r, c), expected.x(), 0.02);
        EXPECT_NEAR(map.raw_y.at<float>(r, c), expected.y(), 0.02);
        if (!map.valid.at<uint8_t>(r - 1, c) || !map.valid.at<uint8_t>(r + 1, c) ||
            !map.valid.at<uint8_t>(r, c - 1) || !map.valid.at<uint8_t>(r, c + 1)) {
          continue;
        }
        const Eigen::Vector2d du = 0.5 * (raw_of(r, c + 1) - raw_of(r, c - 1));
        const Eigen::Vector2d dv = 0.5 * (raw_of(r + 1, c) - raw_of(r - 1, c));
        const double density = std::sqrt(std::abs(du.x() * dv.y() - du.y() * dv.x()));
        EXPECT_NEAR(map.density.at<float>(r, c), density, 0.02 * density + 0.01);
        ++checked;
      }
    }
    EXPECT_GT(checked, 200) << camera->Describe();
  }
}

TEST(SamplingMap, PairWithForwardMotionShiftsRows) {
  // Driving 2 m straight ahead: frame i's cell (r, c) is 2 m closer to frame
  // j, i.e. frame j's own cell (r + 2 / res, c), since the plane (no pitch, no
  // roll) is the same.
  const auto camera = MakeTestCamera(testing::TestBarrel());
  const RoadPlane plane{1.6, 0.0, 0.0};
  const BevGrid grid = testing::TestGrid();
  BevMapper mapper(camera, Pose::Identity(), plane, grid);
  const BevSamplingMap own = mapper.Map();
  // vehicle_j_from_vehicle_i: a point 10 m ahead of i is 8 m ahead of j.
  const Pose j_from_i = PoseFromXyzRpy(-2.0, 0, 0, 0, 0, 0);
  const BevSamplingMap pair = mapper.MapPair(j_from_i);
  const int shift = static_cast<int>(std::lround(2.0 / grid.resolution));
  int compared = 0;
  for (int r = 1; r + shift + 1 < grid.rows(); ++r) {
    for (int c = 0; c < grid.cols(); ++c) {
      EXPECT_EQ(pair.valid.at<uint8_t>(r, c), own.valid.at<uint8_t>(r + shift, c));
      if (!pair.valid.at<uint8_t>(r, c)) continue;
      EXPECT_NEAR(pair.raw_x.at<float>(r, c), own.raw_x.at<float>(r + shift, c), 1e-3);
      EXPECT_NEAR(pair.raw_y.at<float>(r, c), own.raw_y.at<float>(r + shift, c), 1e-3);
      EXPECT_NEAR(pair.density.at<float>(r, c), own.density.at<float>(r + shift, c), 1e-3);
      ++compared;
    }
  }
  EXPECT_GT(compared, 1000);
  // Frame i's nearest cells are now 2..2.5 m ahead of frame j: below its image.
  for (int r = grid.rows() - 8; r < grid.rows(); ++r) {
    for (int c = 0; c < grid.cols(); ++c) EXPECT_FALSE(pair.valid.at<uint8_t>(r, c));
  }
  // Reusing the buffers gives the same map.
  BevSamplingMap reused = own;
  mapper.MapPair(j_from_i, &reused);
  EXPECT_EQ(cv::norm(reused.raw_x, pair.raw_x, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(reused.valid, pair.valid, cv::NORM_INF), 0.0);
}

TEST(SamplingMap, CameraBelowPlaneSeesNothing) {
  const auto camera = MakeTestCamera();
  BevMapper mapper(camera, Pose::Identity(), RoadPlane{1.6, 0, 0}, testing::TestGrid());
  const BevSamplingMap map = mapper.MapPair(PoseFromXyzRpy(0, 0, -3.0, 0, 0, 0));
  EXPECT_EQ(map.valid_count, 0);
  EXPECT_EQ(cv::countNonZero(map.valid), 0);
  EXPECT_EQ(map.status.at<uint8_t>(0, 0), static_cast<uint8_t>(CellStatus::kBehindCamera));
}

TEST(SamplingMap, FootprintFollowsDensity) {
  const auto camera = MakeTestCamera();
  BevMapper mapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid());
  const BevSamplingMap map = mapper.Map();
  // Near field: several pixels per cell -> a mip level above 0; far field: level 0.
  const int near_row = map.rows - 2, far_row = 1, col = map.cols / 2;
  ASSERT_TRUE(map.valid.at<uint8_t>(near_row, col));
  ASSERT_TRUE(map.valid.at<uint8_t>(far_row, col));
  const cv::Vec4f near = map.footprint.at<cv::Vec4f>(near_row, col);
  const cv::Vec4f far = map.footprint.at<cv::Vec4f>(far_row, col);
  EXPECT_GT(map.density.at<float>(near_row, col), 2.0f);
  EXPECT_GT(near[0], 0.5f);
  EXPECT_EQ(far[0], 0.f);
  EXPECT_GE(far[3], 1.f);
  EXPECT_GE(map.levels_needed, 2);
  BevMapOptions point;
  point.anti_alias = false;
  BevMapper point_mapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid(),
                         cv::Mat(), point);
  const BevSamplingMap point_map = point_mapper.Map();
  EXPECT_EQ(point_map.levels_needed, 1);
  EXPECT_EQ(point_map.footprint.at<cv::Vec4f>(near_row, col)[3], 1.f);
  EXPECT_EQ(cv::norm(point_map.density, map.density, cv::NORM_INF), 0.0);
}

TEST(SamplingMap, RejectsBadInputs) {
  const auto camera = MakeTestCamera();
  EXPECT_THROW(BevMapper(camera, Pose::Identity(), RoadPlane{-1, 0, 0}, testing::TestGrid()),
               Error);
  EXPECT_THROW(BevMapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid(),
                         cv::Mat::zeros(10, 10, CV_8UC1)),
               Error);
  BevMapOptions bad;
  bad.max_anisotropy = 0;
  EXPECT_THROW(BevMapper(camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid(),
                         cv::Mat(), bad),
               Error);
}

}  // namespace
}  // namespace bipm
