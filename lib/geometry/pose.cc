#include "geometry/pose.h"

#include <cmath>

namespace bipm {

Eigen::Matrix3d RotationX(double angle) {
  return Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()).toRotationMatrix();
}
Eigen::Matrix3d RotationY(double angle) {
  return Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
}
Eigen::Matrix3d RotationZ(double angle) {
  return Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

Pose PoseFromXyzRpy(double x, double y, double z, double roll, double pitch, double yaw) {
  Pose pose = Pose::Identity();
  pose.linear() = RotationZ(yaw) * RotationY(pitch) * RotationX(roll);
  pose.translation() = Eigen::Vector3d(x, y, z);
  return pose;
}

Pose PoseFromXyzRpy(const std::array<double, 6>& v) {
  return PoseFromXyzRpy(v[0], v[1], v[2], v[3], v[4], v[5]);
}

std::array<double, 6> XyzRpyFromPose(const Pose& pose) {
  const Eigen::Matrix3d& r = pose.linear();
  const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  const double roll = std::atan2(r(2, 1), r(2, 2));
  const double yaw = std::atan2(r(1, 0), r(0, 0));
  const Eigen::Vector3d t = pose.translation();
  return {t.x(), t.y(), t.z(), roll, pitch, yaw};
}

Pose InterpolatePose(const Pose& a, const Pose& b, double fraction) {
  const Eigen::Quaterniond qa(a.linear());
  const Eigen::Quaterniond qb(b.linear());
  Pose out = Pose::Identity();
  out.linear() = qa.slerp(fraction, qb).normalized().toRotationMatrix();
  out.translation() = (1.0 - fraction) * a.translation() + fraction * b.translation();
  return out;
}

double RotationAngleBetween(const Pose& a, const Pose& b) {
  const Eigen::AngleAxisd delta(a.linear().transpose() * b.linear());
  return std::abs(delta.angle());
}

}  // namespace bipm
