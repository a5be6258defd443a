#include "geometry/road_plane.h"

#include <cmath>

#include "core/error.h"

namespace bipm {

Pose RoadPlane::RoadFromVehicle() const {
  Pose pose = Pose::Identity();
  pose.linear() = RotationY(pitch) * RotationX(roll);
  pose.translation() = Eigen::Vector3d(0.0, 0.0, -height);
  return pose;
}

Pose PlanarMotion(const Pose& vehicle_i_from_vehicle_j, const RoadPlane& plane) {
  const Pose road_from_vehicle = plane.RoadFromVehicle();
  const Pose road_i_from_road_j =
      road_from_vehicle * vehicle_i_from_vehicle_j * road_from_vehicle.inverse();
  const Eigen::Matrix3d& r = road_i_from_road_j.linear();
  Pose in_plane = Pose::Identity();
  in_plane.linear() = RotationZ(std::atan2(r(1, 0), r(0, 0)));
  in_plane.translation() = Eigen::Vector3d(road_i_from_road_j.translation().x(),
                                           road_i_from_road_j.translation().y(), 0.0);
  return road_from_vehicle.inverse() * in_plane * road_from_vehicle;
}

void RoadPlane::Validate() const {
  BIPM_CHECK(std::isfinite(height) && height > 0.05 && height < 20.0,
             "road plane: height must be in (0.05, 20) m, got ", height);
  BIPM_CHECK(std::isfinite(pitch) && std::abs(pitch) < 1.2,
             "road plane: |pitch| must be < 1.2 rad, got ", pitch);
  BIPM_CHECK(std::isfinite(roll) && std::abs(roll) < 1.2,
             "road plane: |roll| must be < 1.2 rad, got ", roll);
}

int BevGrid::rows() const { return static_cast<int>(std::lround((x_max - x_min) / resolution)); }
int BevGrid::cols() const { return static_cast<int>(std::lround((y_max - y_min) / resolution)); }

Eigen::Vector2d BevGrid::CellCenter(double row, double col) const {
  return {x_max - (row + 0.5) * resolution, y_min + (col + 0.5) * resolution};
}

Eigen::Vector2d BevGrid::CellOf(double x, double y) const {
  return {(x_max - x) / resolution - 0.5, (y - y_min) / resolution - 0.5};
}

Eigen::Matrix3d BevGrid::RoadFromBevPixel() const {
  Eigen::Matrix3d m;
  // x = x_max - (v + 0.5) res ; y = y_min + (u + 0.5) res
  m << 0.0, -resolution, x_max - 0.5 * resolution,  //
      resolution, 0.0, y_min + 0.5 * resolution,    //
      0.0, 0.0, 1.0;
  return m;
}

void BevGrid::Validate(int multiple_of) const {
  BIPM_CHECK(std::isfinite(x_min) && std::isfinite(x_max) && std::isfinite(y_min) &&
                 std::isfinite(y_max) && std::isfinite(resolution),
             "BEV grid: non-finite value");
  BIPM_CHECK(resolution > 0.0, "BEV grid: resolution must be > 0, got ", resolution);
  BIPM_CHECK(x_max > x_min && y_max > y_min, "BEV grid: empty range x [", x_min, ", ", x_max,
             "] y [", y_min, ", ", y_max, "]");
  const double cells = (x_max - x_min) / resolution * ((y_max - y_min) / resolution);
  BIPM_CHECK(cells <= 64.0e6, "BEV grid: ", cells, " cells is more than the limit of 64e6");
  const double row_error = std::abs((x_max - x_min) / resolution - rows());
  const double col_error = std::abs((y_max - y_min) / resolution - cols());
  BIPM_CHECK(row_error < 1e-6 && col_error < 1e-6,
             "BEV grid: ranges must be whole multiples of the resolution");
  BIPM_CHECK(rows() % multiple_of == 0 && cols() % multiple_of == 0, "BEV grid: ", rows(), "x",
             cols(), " is not a multiple of ", multiple_of);
}

}  // namespace bipm
