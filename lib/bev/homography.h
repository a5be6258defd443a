// Plane-induced homographies between the BEV grid and the undistorted image.
//
// A BEV pixel (u = col, v = row, 1) is a road point (grid.RoadFromBevPixel());
// the road point is moved into the vehicle frame by the road plane, into the
// camera frame by the extrinsics and projected with K. Because every BEV pixel
// lies on the plane z_road = 0, the chain collapses to one 3x3 matrix.
//
// Scale: the returned matrices are NOT normalised. Their third output
// coordinate is the depth (metres along the optical axis) of the road point,
// so "w > 0" means "in front of the camera". Any scale works with OpenCV
// (cv::warpPerspective(undistorted, bev, H, size, INTER_LINEAR | WARP_INVERSE_MAP)).
#pragma once

#include <Eigen/Core>
#include <string>

#include "camera/camera_model.h"
#include "geometry/pose.h"
#include "geometry/road_plane.h"

namespace bipm {

// Undistorted image pixel (homogeneous) of BEV pixel (u, v, 1) of the frame's
// own grid. vehicle_from_camera: the camera's extrinsics (identity for the
// RobotCar stereo centre camera, whose frame is the vehicle frame).
Eigen::Matrix3d ImageFromBev(const CameraModel& camera, const Pose& vehicle_from_camera,
                             const RoadPlane& plane, const BevGrid& grid);

// The BEV grid of frame i, whose road plane is fixed in the world (attached to
// frame i's road frame), seen by the camera of frame j.
// vehicle_j_from_vehicle_i maps points of vehicle frame i into vehicle frame j
// (Trajectory::Relative(t_j, t_i)). With the identity it equals ImageFromBev.
Eigen::Matrix3d ImageJFromBevI(const CameraModel& camera, const Pose& vehicle_from_camera,
                               const RoadPlane& plane, const BevGrid& grid,
                               const Pose& vehicle_j_from_vehicle_i);

// image_from_road (4x4 rigid, optical frame of camera j from road frame of
// frame i): the rigid part of the chain above, for depth and horizon tests.
Pose ImageJFromRoadI(const CameraModel& camera, const Pose& vehicle_from_camera,
                     const RoadPlane& plane, const Pose& vehicle_j_from_vehicle_i);

// True when camera j's centre lies above the road plane of frame i (z_road < 0):
// a camera below the plane sees its underside, so no cell is valid then.
bool CameraAbovePlane(const Pose& vehicle_from_camera, const RoadPlane& plane,
                      const Pose& vehicle_j_from_vehicle_i);

// The homography as the user should see it: row-major text with its
// convention and the OpenCV call that reproduces the IPM.
std::string DescribeHomography(const Eigen::Matrix3d& image_from_bev, const BevGrid& grid);

}  // namespace bipm
