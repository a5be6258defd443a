// One camera interface for the RobotCar LUT model and a plain OpenCV
// pinhole + radial-tangential model.
//
// Frames: the camera frame is RobotCar's (x forward, y right, z down); the
// image frame is the optical one (z forward, x right, y down);
// image_from_camera = G_camera_image^-1. Pixels: integer coordinates are pixel
// centres (OpenCV); (u, v) = (column, row).
//
// Two pixel spaces: "undistorted" (pinhole with intrinsics K) and "raw" (what
// the sensor recorded). Projection is camera point -> undistorted -> raw.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "geometry/pose.h"

namespace bipm {

class CameraModel {
 public:
  virtual ~CameraModel() = default;

  // Raw image size; the undistorted image has the same size.
  virtual int width() const = 0;
  virtual int height() const = 0;
  // Intrinsics of the undistorted image.
  const Eigen::Matrix3d& K() const { return K_; }
  // image_from_camera (optical frame from RobotCar camera frame).
  const Pose& image_from_camera() const { return image_from_camera_; }

  // Undistorted pixel -> raw pixel; nullopt where the model has no value
  // (outside the LUT or the valid lens area).
  virtual std::optional<Eigen::Vector2d> UndistortedToRaw(
      const Eigen::Vector2d& undistorted) const = 0;
  // Raw pixel -> undistorted pixel (iterative inverse).
  virtual std::optional<Eigen::Vector2d> RawToUndistorted(const Eigen::Vector2d& raw) const = 0;

  // Camera-frame point -> undistorted pixel; nullopt behind the camera.
  std::optional<Eigen::Vector2d> ProjectToUndistorted(const Eigen::Vector3d& p_in_camera) const;
  // Camera-frame point -> raw pixel.
  std::optional<Eigen::Vector2d> ProjectToRaw(const Eigen::Vector3d& p_in_camera) const;
  // Unit ray in the camera frame through an undistorted pixel.
  Eigen::Vector3d RayFromUndistorted(const Eigen::Vector2d& undistorted) const;

  // Maps (CV_32FC1 x, y) from undistorted pixel to raw pixel, for cv::remap;
  // -1 where undefined. Computed once per model and cached.
  void UndistortMaps(cv::Mat* map_x, cv::Mat* map_y) const;
  // The SDK's undistortion: raw (demosaiced) image bilinearly sampled at each
  // undistorted pixel's raw position.
  cv::Mat Undistort(const cv::Mat& raw) const;

  virtual std::string Describe() const = 0;

 protected:
  Eigen::Matrix3d K_ = Eigen::Matrix3d::Identity();
  Pose image_from_camera_ = Pose::Identity();

 private:
  mutable std::mutex map_mutex_;
  mutable cv::Mat cached_map_x_, cached_map_y_;
};

// Radial-tangential (Brown-Conrady, OpenCV order k1 k2 p1 p2 k3) lens.
struct RadialTangential {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  // Normalised undistorted -> normalised distorted coordinates.
  Eigen::Vector2d Distort(const Eigen::Vector2d& normalized) const;
  // Inverse by fixed-point + Newton iteration; nullopt if it does not converge.
  std::optional<Eigen::Vector2d> Undistort(const Eigen::Vector2d& distorted) const;
};

// Pinhole + OpenCV distortion. Raw intrinsics K_raw may differ from the
// undistorted image's K.
class OpencvCameraModel : public CameraModel {
 public:
  OpencvCameraModel(int width, int height, const Eigen::Matrix3d& K_undistorted,
                    const Eigen::Matrix3d& K_raw, const RadialTangential& distortion,
                    const Pose& image_from_camera);
  // Reads an OpenCV-style calibration YAML (cv::FileStorage): image_width,
  // image_height, camera_matrix, distortion_coefficients, and optional
  // new_camera_matrix (else camera_matrix) and G_camera_image (4x4; default
  // the RobotCar axes permutation).
  static std::unique_ptr<OpencvCameraModel> FromYaml(const std::string& path);

  int width() const override { return width_; }
  int height() const override { return height_; }
  std::optional<Eigen::Vector2d> UndistortedToRaw(
      const Eigen::Vector2d& undistorted) const override;
  std::optional<Eigen::Vector2d> RawToUndistorted(const Eigen::Vector2d& raw) const override;
  std::string Describe() const override;
  const Eigen::Matrix3d& K_raw() const { return K_raw_; }
  const RadialTangential& distortion() const { return distortion_; }

 private:
  int width_, height_;
  Eigen::Matrix3d K_raw_;
  RadialTangential distortion_;
};

// The RobotCar SDK model: fx fy cx cy + G_camera_image, and a LUT giving the
// raw position of every undistorted pixel.
class LutCameraModel : public CameraModel {
 public:
  // lut_x, lut_y: width*height raw coordinates, row-major over undistorted pixels.
  LutCameraModel(int width, int height, const Eigen::Matrix3d& K, const Pose& image_from_camera,
                 std::vector<double> lut_x, std::vector<double> lut_y, std::string name);

  int width() const override { return width_; }
  int height() const override { return height_; }
  // Bilinear interpolation of the LUT (its entries sit at integer pixels).
  std::optional<Eigen::Vector2d> UndistortedToRaw(
      const Eigen::Vector2d& undistorted) const override;
  std::optional<Eigen::Vector2d> RawToUndistorted(const Eigen::Vector2d& raw) const override;
  std::string Describe() const override;
  const std::vector<double>& lut_x() const { return lut_x_; }
  const std::vector<double>& lut_y() const { return lut_y_; }

 private:
  int width_, height_;
  std::vector<double> lut_x_, lut_y_;
  std::string name_;
};

// The RobotCar axes: image frame (z fwd, x right, y down) to camera frame
// (x fwd, y right, z down); the G_camera_image of every SDK model.
Pose RobotcarCameraFromImage();

}  // namespace bipm
