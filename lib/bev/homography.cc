#include "bev/homography.h"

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

}  // namespace bipm
