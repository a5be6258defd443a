#include "bev/homography.h"

#include <iomanip>
#include <sstream>

namespace bipm {

Pose ImageJFromRoadI(const CameraModel& camera, const Pose& vehicle_from_camera,
                     const RoadPlane& plane, const Pose& vehicle_j_from_vehicle_i) {
  return camera.image_from_camera() * vehicle_from_camera.inverse() * vehicle_j_from_vehicle_i *
         plane.VehicleFromRoad();
}

Eigen::Matrix3d ImageJFromBevI(const CameraModel& camera, const Pose& vehicle_from_camera,
                               const RoadPlane& plane, const BevGrid& grid,
                               const Pose& vehicle_j_from_vehicle_i) {
  const Pose image_from_road =
      ImageJFromRoadI(camera, vehicle_from_camera, plane, vehicle_j_from_vehicle_i);
  // Road points have z = 0, so only the first two rotation columns and the
  // translation survive: p_image = [r1 r2 t] (x, y, 1).
  Eigen::Matrix3d rigid_on_plane;
  rigid_on_plane.col(0) = image_from_road.linear().col(0);
  rigid_on_plane.col(1) = image_from_road.linear().col(1);
  rigid_on_plane.col(2) = image_from_road.translation();
  return camera.K() * rigid_on_plane * grid.RoadFromBevPixel();
}

Eigen::Matrix3d ImageFromBev(const CameraModel& camera, const Pose& vehicle_from_camera,
                             const RoadPlane& plane, const BevGrid& grid) {
  return ImageJFromBevI(camera, vehicle_from_camera, plane, grid, Pose::Identity());
}

bool CameraAbovePlane(const Pose& vehicle_from_camera, const RoadPlane& plane,
                      const Pose& vehicle_j_from_vehicle_i) {
  const Eigen::Vector3d camera_in_road =
      plane.RoadFromVehicle() *
      (vehicle_j_from_vehicle_i.inverse() * vehicle_from_camera.translation());
  return camera_in_road.z() < 0.0;
}

std::string DescribeHomography(const Eigen::Matrix3d& h, const BevGrid& grid) {
  std::ostringstream out;
  out << std::setprecision(12);
  out << "# image_from_bev: BEV pixel (u = col, v = row, 1) -> UNDISTORTED image pixel\n"
      << "# (OpenCV convention, 3x3 row-major; third coordinate = depth in metres).\n"
      << "# BEV grid " << grid.rows() << " rows x " << grid.cols() << " cols, x " << grid.x_min
      << ".." << grid.x_max << " m, y " << grid.y_min << ".." << grid.y_max << " m, "
      << grid.resolution << " m/px.\n"
      << "# IPM of an undistorted image: cv::warpPerspective(undistorted, bev, H, cv::Size("
      << grid.cols() << ", " << grid.rows() << "), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP)\n";
  for (int i = 0; i < 3; ++i) {
    out << h(i, 0) << " " << h(i, 1) << " " << h(i, 2) << "\n";
  }
  return out.str();
}

}  // namespace bipm
