// The picture of a road-plane alignment: how well two frames agree on the
// road under a plane (bipm calibrate's overlay, before | after).
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "camera/camera_model.h"
#include "geometry/pose.h"
#include "geometry/road_plane.h"

namespace bipm {

// BEV of frame j (red) against frame k warped into j's grid (cyan), BGR
// CV_8UC3 of the grid's size, `label` written in the top left corner.
// grey_j, grey_k: undistorted grey images in [0, 1] (CV_32F);
// vehicle_k_from_vehicle_j maps points of vehicle frame j into frame k.
cv::Mat AlignmentOverlayPanel(const cv::Mat& grey_j, const cv::Mat& grey_k,
                              const CameraModel& camera, const Pose& vehicle_from_camera,
                              const RoadPlane& plane, const BevGrid& grid,
                              const Pose& vehicle_k_from_vehicle_j, const std::string& label);

}  // namespace bipm
