// Rigid transforms in the RobotCar convention. A transform is named
// target_from_source: p_in_target = target_from_source * p_in_source.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

namespace bipm {

using Pose = Eigen::Isometry3d;

// RobotCar/SDK 6-vector (x, y, z, roll, pitch, yaw) -> SE(3), with rotation
// Rz(yaw) * Ry(pitch) * Rx(roll), as in the SDK's build_se3_transform.
Pose PoseFromXyzRpy(double x, double y, double z, double roll, double pitch, double yaw);
Pose PoseFromXyzRpy(const std::array<double, 6>& xyzrpy);
// Inverse of PoseFromXyzRpy (pitch in [-pi/2, pi/2]).
std::array<double, 6> XyzRpyFromPose(const Pose& pose);

// Elementary rotations with the SDK's sign conventions.
Eigen::Matrix3d RotationX(double angle);
Eigen::Matrix3d RotationY(double angle);
Eigen::Matrix3d RotationZ(double angle);

// Rotation SLERP and translation lerp; fraction 0 gives a, 1 gives b.
Pose InterpolatePose(const Pose& a, const Pose& b, double fraction);

// Angle of the rotation of a^-1 * b in radians.
double RotationAngleBetween(const Pose& a, const Pose& b);

}  // namespace bipm
