#include "geometry/pose.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "geometry/trajectory.h"

namespace bipm {
namespace {

TEST(Pose, SdkRotationOrderIsRzRyRx) {
  const double roll = 0.1, pitch = -0.2, yaw = 0.3;
  const Pose pose = PoseFromXyzRpy(1, 2, 3, roll, pitch, yaw);
  // Hand-written Rz * Ry * Rx.
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch),
               cy = std::cos(yaw), sy = std::sin(yaw);
  Eigen::Matrix3d expected;
  expected << cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,  //
      sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,          //
      -sp, cp * sr, cp * cr;
  EXPECT_LT((pose.linear() - expected).norm(), 1e-12);
  EXPECT_EQ(pose.translation(), Eigen::Vector3d(1, 2, 3));
  const auto back = XyzRpyFromPose(pose);
  EXPECT_NEAR(back[3], roll, 1e-12);
  EXPECT_NEAR(back[4], pitch, 1e-12);
  EXPECT_NEAR(back[5], yaw, 1e-12);
}

TEST(Trajectory, InterpolatesWithRealFractionAndSlerp) {
  // Yaw 0 -> 90 degrees about z, x 0 -> 10 m, over 1000 us.
  Trajectory trajectory(
      {1000, 2000}, {PoseFromXyzRpy(0, 0, 0, 0, 0, 0), PoseFromXyzRpy(10, 0, 0, 0, 0, M_PI / 2)});
  const auto mid = trajectory.At(1250);
  ASSERT_TRUE(mid.has_value());
  // Hand-computed: fraction 0.25 -> x 2.5 m, yaw 22.5 degrees (SLERP about a fixed axis is linear).
  EXPECT_NEAR(mid->translation().x(), 2.5, 1e-12);
  EXPECT_NEAR(XyzRpyFromPose(*mid)[5], M_PI / 8, 1e-12);
  // The SDK's integer division would give fraction 0 here.
  EXPECT_GT(mid->translation().x(), 0.0);
  EXPECT_FALSE(trajectory.At(999).has_value());
  EXPECT_FALSE(trajectory.At(2001).has_value());
  EXPECT_TRUE(trajectory.At(2000).has_value());
}

TEST(Trajectory, RelativePoseIsVehicleIFromVehicleJ) {
  Trajectory trajectory(
      {0, 100}, {PoseFromXyzRpy(5, 0, 0, 0, 0, 0), PoseFromXyzRpy(5, 3, 0, 0, 0, M_PI / 2)});
  const auto i_from_j = trajectory.Relative(0, 100);
  ASSERT_TRUE(i_from_j.has_value());
  // The origin of vehicle j is 3 m to the right of vehicle i.
  EXPECT_LT((*i_from_j * Eigen::Vector3d::Zero() - Eigen::Vector3d(0, 3, 0)).norm(), 1e-12);
  // j's forward axis is i's right axis.
  EXPECT_LT((i_from_j->linear() * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(),
            1e-12);
}

TEST(Trajectory, RejectsNonIncreasingTimestamps) {
  EXPECT_THROW(Trajectory({0, 0}, {Pose::Identity(), Pose::Identity()}), Error);
}

}  // namespace
}  // namespace bipm
