#include "geometry/road_plane.h"

#include <gtest/gtest.h>

#include <algorithm>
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

// A motion along a tilted road plane: x, y and yaw in the road frame.
Pose AlongThePlane(const RoadPlane& plane, double x, double y, double yaw) {
  const Pose road_i_from_road_j = PoseFromXyzRpy(x, y, 0.0, 0.0, 0.0, yaw);
  return plane.VehicleFromRoad() * road_i_from_road_j * plane.RoadFromVehicle();
}

TEST(PlanarMotion, KeepsAMotionAlongThePlane) {
  const RoadPlane plane{1.6, -2.0 * M_PI / 180.0, 0.4 * M_PI / 180.0};
  const Pose motion = AlongThePlane(plane, 12.5, -0.8, 0.07);
  const Pose planar = PlanarMotion(motion, plane);
  EXPECT_LT((planar.matrix() - motion.matrix()).norm(), 1e-12);
}

// The out-of-plane part of a VO step (pitch, roll, height) is removed. What
// a stitcher sees of it: a road point of frame i is looked up along the ray
// from vehicle j through where the motion puts it, and that ray meets the
// road at a point that should be the road point itself.
TEST(PlanarMotion, RemovesPitchRollAndHeightDrift) {
  const RoadPlane plane{1.6, -2.0 * M_PI / 180.0, 0.0};
  const Pose truth = AlongThePlane(plane, 20.0, 0.5, -0.03);
  // VO drift in the vehicle frame of j: 0.1 deg nose-up, 0.05 deg roll, 3 cm down.
  const Pose drift = PoseFromXyzRpy(0.0, 0.0, 0.03, 0.05 * M_PI / 180.0, 0.1 * M_PI / 180.0, 0.0);
  const Pose vo = truth * drift;
  const Pose planar = PlanarMotion(vo, plane);
  const Pose road_from_vehicle = plane.RoadFromVehicle();
  auto misplaced = [&](const Pose& i_from_j, const Eigen::Vector3d& p_in_road_i) {
    const Eigen::Vector3d p_in_vehicle_i = road_from_vehicle.inverse() * p_in_road_i;
    const Eigen::Vector3d looked_up = i_from_j.inverse() * p_in_vehicle_i;  // in vehicle j
    const Eigen::Vector3d ray = road_from_vehicle.linear() * looked_up;     // in road j
    const Eigen::Vector3d origin = road_from_vehicle.translation();
    const Eigen::Vector3d hit = origin - origin.z() / ray.z() * ray;  // z_road = 0
    const Eigen::Vector3d truth_in_road_j = road_from_vehicle * (truth.inverse() * p_in_vehicle_i);
    return (hit - truth_in_road_j).norm();
  };
  double worst_vo = 0.0, worst_planar = 0.0;
  for (const double x : {24.0, 30.0, 36.0})  // 4-16 m ahead of frame j
    for (const double y : {-5.0, 0.0, 5.0}) {
      worst_vo = std::max(worst_vo, misplaced(vo, {x, y, 0.0}));
      worst_planar = std::max(worst_planar, misplaced(planar, {x, y, 0.0}));
    }
  EXPECT_GT(worst_vo, 0.1);
  // Left: the in-plane shift of a pitch about the vehicle origin, 1.6 m
  // above the road (1.6 m * 0.1 deg = 3 mm).
  EXPECT_LT(worst_planar, 0.004);
  const Pose twice = PlanarMotion(planar, plane);
  EXPECT_LT((twice.matrix() - planar.matrix()).norm(), 1e-12);
}

}  // namespace
}  // namespace bipm
