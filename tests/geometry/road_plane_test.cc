#include "geometry/road_plane.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace bipm {
namespace {

TEST(RoadPlane, LevelPlaneHeightOnly) {
  RoadPlane plane{1.6, 0.0, 0.0};
  // A point on the road 1.6 m below the vehicle origin (z down) is at z_road = 0.
  const Eigen::Vector3d p_in_road = plane.RoadFromVehicle() * Eigen::Vector3d(5, 1, 1.6);
  EXPECT_LT((p_in_road - Eigen::Vector3d(5, 1, 0)).norm(), 1e-12);
}

TEST(RoadPlane, NegativePitchMeansCameraLooksDown) {
  // Nose-down by 5 degrees: the vehicle's forward axis points into the road.
  RoadPlane plane{1.5, -5.0 * M_PI / 180.0, 0.0};
  const Pose road_from_vehicle = plane.RoadFromVehicle();
  const Eigen::Vector3d forward_in_road = road_from_vehicle.linear() * Eigen::Vector3d::UnitX();
  EXPECT_GT(forward_in_road.z(), 0.0);  // z is down in the road frame
  // The vehicle's optical axis hits the road at distance height / tan(5 deg).
  const double distance = 1.5 / std::tan(5.0 * M_PI / 180.0);
  const Eigen::Vector3d hit_in_vehicle =
      distance / std::cos(5.0 * M_PI / 180.0) * Eigen::Vector3d::UnitX();
  EXPECT_NEAR((road_from_vehicle * hit_in_vehicle).z(), 0.0, 1e-9);
  // The vehicle origin is straight above the road-frame origin.
  EXPECT_LT((road_from_vehicle * Eigen::Vector3d::Zero() - Eigen::Vector3d(0, 0, -1.5)).norm(),
            1e-12);
}

TEST(BevGrid, CellCentresFollowConvention) {
  BevGrid grid;
  grid.x_min = 2;
  grid.x_max = 10;
  grid.y_min = -2;
  grid.y_max = 2;
  grid.resolution = 0.5;
  EXPECT_EQ(grid.rows(), 16);
  EXPECT_EQ(grid.cols(), 8);
  const Eigen::Vector2d top_left = grid.CellCenter(0, 0);
  EXPECT_DOUBLE_EQ(top_left.x(), 9.75);                                              // far edge
  EXPECT_DOUBLE_EQ(top_left.y(), -1.75);                                             // left
  const Eigen::Vector3d road = grid.RoadFromBevPixel() * Eigen::Vector3d(7, 15, 1);  // u=col, v=row
  EXPECT_DOUBLE_EQ(road.x(), grid.CellCenter(15, 7).x());
  EXPECT_DOUBLE_EQ(road.y(), grid.CellCenter(15, 7).y());
  const Eigen::Vector2d rc = grid.CellOf(road.x(), road.y());
  EXPECT_NEAR(rc.x(), 15, 1e-12);
  EXPECT_NEAR(rc.y(), 7, 1e-12);
  EXPECT_NO_THROW(grid.Validate(8));
  EXPECT_THROW(grid.Validate(16), Error);
}

TEST(BevGrid, AbsurdSizeRefused) {
  BevGrid grid;
  grid.resolution = 1e-5;
  EXPECT_THROW(grid.Validate(), Error);
}

}  // namespace
}  // namespace bipm
