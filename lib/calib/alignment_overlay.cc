#include "calib/alignment_overlay.h"

#include <opencv2/imgproc.hpp>

#include "bev/homography.h"

namespace bipm {

cv::Mat AlignmentOverlayPanel(const cv::Mat& grey_j, const cv::Mat& grey_k,
                              const CameraModel& camera, const Pose& vehicle_from_camera,
                              const RoadPlane& plane, const BevGrid& grid,
                              const Pose& vehicle_k_from_vehicle_j, const std::string& label) {
  const cv::Size size(grid.cols(), grid.rows());
  auto warp = [&](const cv::Mat& image, const Eigen::Matrix3d& H) {
    cv::Mat Hcv(3, 3, CV_64F), bev;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) Hcv.at<double>(r, c) = H(r, c);
    }
    cv::warpPerspective(image, bev, Hcv, size, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                        cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::Mat bev8;
    bev.convertTo(bev8, CV_8U, 255.0);
    return bev8;
  };
  const cv::Mat bev_j = warp(grey_j, ImageFromBev(camera, vehicle_from_camera, plane, grid));
  const cv::Mat bev_k = warp(
      grey_k, ImageJFromBevI(camera, vehicle_from_camera, plane, grid, vehicle_k_from_vehicle_j));
  cv::Mat panel;
  cv::merge(std::vector<cv::Mat>{bev_k, bev_k, bev_j}, panel);  // BGR: cyan = k, red = j
  cv::putText(panel, label, cv::Point(8, 24), cv::FONT_HERSHEY_SIMPLEX, 0.7,
              cv::Scalar(255, 255, 255), 2);
  return panel;
}

}  // namespace bipm
