#include "bev/homography.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "bev/bev_test_util.h"

namespace bipm {
namespace {

using testing::MakeTestCamera;

Eigen::Vector2d Apply(const Eigen::Matrix3d& h, double u, double v) {
  const Eigen::Vector3d q = h * Eigen::Vector3d(u, v, 1.0);
  return q.head<2>() / q.z();
}

// Independent chain: road point -> vehicle -> camera -> CameraModel projection.
Eigen::Vector2d ProjectRoadPoint(const CameraModel& camera, const Pose& vehicle_from_camera,
                                 const RoadPlane& plane, const Eigen::Vector2d& xy) {
  const Eigen::Vector3d p_in_vehicle = plane.VehicleFromRoad() * Eigen::Vector3d(xy.x(), xy.y(), 0);
  const auto pixel = camera.ProjectToUndistorted(vehicle_from_camera.inverse() * p_in_vehicle);
  EXPECT_TRUE(pixel.has_value());
  return pixel.value_or(Eigen::Vector2d::Zero());
}

TEST(Homography, MatchesDirectProjectionOfRoadPoints) {
  const auto camera = MakeTestCamera();
  const Pose vehicle_from_camera = PoseFromXyzRpy(0.3, -0.2, 0.1, 0.01, -0.02, 0.03);
  const RoadPlane plane{1.7, -0.08, 0.02};
  const BevGrid grid = testing::TestGrid();
  const Eigen::Matrix3d h = ImageFromBev(*camera, vehicle_from_camera, plane, grid);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ru(0, grid.cols() - 1), rv(0, grid.rows() - 1);
  for (int i = 0; i < 200; ++i) {
    const double u = ru(rng), v = rv(rng);
    const Eigen::Vector2d road = grid.CellCenter(v, u);
    const Eigen::Vector2d expected = ProjectRoadPoint(*camera, vehicle_from_camera, plane, road);
    EXPECT_LT((Apply(h, u, v) - expected).norm(), 1e-6) << "u=" << u << " v=" << v;
  }
}

TEST(Homography, MarkingCornersWithinHalfPixel) {
  // Corners of a 0.15 m x 3 m dash at 8 m and of a stop line at 15 m.
  const auto camera = MakeTestCamera();
  const RoadPlane plane = testing::TestPlane();
  const BevGrid grid = testing::TestGrid();
  const Eigen::Matrix3d h = ImageFromBev(*camera, Pose::Identity(), plane, grid);
  const std::vector<Eigen::Vector2d> corners = {{8.0, 1.725},  {8.0, 1.875}, {11.0, 1.725},
                                                {11.0, 1.875}, {15.0, -3.0}, {15.3, 3.0}};
  for (const auto& corner : corners) {
    const Eigen::Vector2d rc = grid.CellOf(corner.x(), corner.y());
    const Eigen::Vector2d expected = ProjectRoadPoint(*camera, Pose::Identity(), plane, corner);
    EXPECT_LT((Apply(h, rc.y(), rc.x()) - expected).norm(), 0.5);
    EXPECT_LT((Apply(h, rc.y(), rc.x()) - expected).norm(), 1e-6);
  }
}

TEST(Homography, PitchConventionByClosedForm) {
  // Camera = vehicle frame, height h, pitch theta (negative: looking down),
  // no roll. A road point x metres straight ahead lies atan(h / x) below the
  // horizontal, i.e. atan(h / x) + theta below the optical axis.
  const auto camera = MakeTestCamera();
  const double height = 1.5, pitch = -0.07;
  const RoadPlane plane{height, pitch, 0.0};
  BevGrid grid = testing::TestGrid();
  grid.y_min = -4.0625;  // put a cell centre on y = 0
  grid.y_max = 3.9375;
  const Eigen::Matrix3d h = ImageFromBev(*camera, Pose::Identity(), plane, grid);
  for (const double x : {5.0, 10.0, 19.0}) {
    const Eigen::Vector2d rc = grid.CellOf(x, 0.0);
    const Eigen::Vector2d pixel = Apply(h, rc.y(), rc.x());
    const double expected_v =
        camera->K()(1, 2) + camera->K()(1, 1) * std::tan(std::atan(height / x) + pitch);
    EXPECT_NEAR(pixel.y(), expected_v, 1e-9);
    EXPECT_NEAR(pixel.x(), camera->K()(0, 2), 1e-9);
  }
  // Depth (third coordinate) is metres along the optical axis.
  const Eigen::Vector2d rc = grid.CellOf(10.0, 0.0);
  const Eigen::Vector3d q = h * Eigen::Vector3d(rc.y(), rc.x(), 1);
  const Eigen::Vector3d p_in_vehicle = plane.VehicleFromRoad() * Eigen::Vector3d(10.0, 0, 0);
  EXPECT_NEAR(q.z(), p_in_vehicle.x(), 1e-9);
}

TEST(Homography, PairMatchesWorldPointsThroughBothPoses) {
  const auto camera = MakeTestCamera();
  const Pose vehicle_from_camera = PoseFromXyzRpy(0.1, 0.05, -0.02, 0.0, 0.01, -0.01);
  const RoadPlane plane = testing::TestPlane();
  const BevGrid grid = testing::TestGrid();
  const Pose world_from_i = PoseFromXyzRpy(100.0, -20.0, 0.3, 0.01, 0.02, 0.7);
  const Pose world_from_j = PoseFromXyzRpy(102.5, -18.9, 0.31, 0.015, 0.01, 0.78);
  const Pose j_from_i = world_from_j.inverse() * world_from_i;
  const Eigen::Matrix3d h = ImageJFromBevI(*camera, vehicle_from_camera, plane, grid, j_from_i);
  for (int r = 0; r < grid.rows(); r += 17) {
    for (int c = 0; c < grid.cols(); c += 9) {
      // The world point of cell (r, c) of frame i's grid.
      const Eigen::Vector2d xy = grid.CellCenter(r, c);
      const Eigen::Vector3d p_in_world =
          world_from_i * (plane.VehicleFromRoad() * Eigen::Vector3d(xy.x(), xy.y(), 0));
      const Eigen::Vector3d p_in_camera_j =
          vehicle_from_camera.inverse() * (world_from_j.inverse() * p_in_world);
      const auto expected = camera->ProjectToUndistorted(p_in_camera_j);
      ASSERT_TRUE(expected.has_value());
      EXPECT_LT((Apply(h, c, r) - *expected).norm(), 1e-6);
    }
  }
  // Identity relative pose gives the frame's own homography.
  EXPECT_LT((ImageJFromBevI(*camera, vehicle_from_camera, plane, grid, Pose::Identity()) -
             ImageFromBev(*camera, vehicle_from_camera, plane, grid))
                .norm(),
            1e-12);
}

TEST(Homography, CameraAbovePlane) {
  const RoadPlane plane{1.5, 0.0, 0.0};
  EXPECT_TRUE(CameraAbovePlane(Pose::Identity(), plane, Pose::Identity()));
  // Frame j 2 m lower than frame i (z down): below frame i's road plane.
  const Pose j_from_i = PoseFromXyzRpy(0, 0, -2.0, 0, 0, 0);
  EXPECT_FALSE(CameraAbovePlane(Pose::Identity(), plane, j_from_i));
}

}  // namespace
}  // namespace bipm
