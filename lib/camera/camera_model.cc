#include "camera/camera_model.h"

#include <cmath>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/error.h"

namespace bipm {

Pose RobotcarCameraFromImage() {
  Pose g = Pose::Identity();
  // Columns: image x (right) -> camera y, image y (down) -> camera z,
  // image z (forward) -> camera x.
  g.linear() << 0, 0, 1,  //
      1, 0, 0,            //
      0, 1, 0;
  return g;
}

std::optional<Eigen::Vector2d> CameraModel::ProjectToUndistorted(
    const Eigen::Vector3d& p_in_camera) const {
  const Eigen::Vector3d p_in_image = image_from_camera_ * p_in_camera;
  if (p_in_image.z() <= 1e-9) return std::nullopt;
  const Eigen::Vector3d h = K_ * p_in_image;
  return Eigen::Vector2d(h.x() / h.z(), h.y() / h.z());
}

std::optional<Eigen::Vector2d> CameraModel::ProjectToRaw(const Eigen::Vector3d& p_in_camera) const {
  const auto undistorted = ProjectToUndistorted(p_in_camera);
  if (!undistorted) return std::nullopt;
  return UndistortedToRaw(*undistorted);
}

Eigen::Vector3d CameraModel::RayFromUndistorted(const Eigen::Vector2d& undistorted) const {
  const Eigen::Vector3d ray_in_image =
      K_.inverse() * Eigen::Vector3d(undistorted.x(), undistorted.y(), 1.0);
  return (image_from_camera_.linear().transpose() * ray_in_image).normalized();
}

void CameraModel::UndistortMaps(cv::Mat* map_x, cv::Mat* map_y) const {
  std::lock_guard<std::mutex> lock(map_mutex_);
  if (cached_map_x_.empty()) {
    cv::Mat mx(height(), width(), CV_32FC1), my(height(), width(), CV_32FC1);
    for (int v = 0; v < height(); ++v) {
      for (int u = 0; u < width(); ++u) {
        const auto raw = UndistortedToRaw(Eigen::Vector2d(u, v));
        mx.at<float>(v, u) = raw ? static_cast<float>(raw->x()) : -1.f;
        my.at<float>(v, u) = raw ? static_cast<float>(raw->y()) : -1.f;
      }
    }
    cached_map_x_ = mx;
    cached_map_y_ = my;
  }
  *map_x = cached_map_x_;
  *map_y = cached_map_y_;
}

cv::Mat CameraModel::Undistort(const cv::Mat& raw) const {
  BIPM_CHECK(raw.cols == width() && raw.rows == height(), "undistort: image is ", raw.cols, "x",
             raw.rows, " but the camera model is ", width(), "x", height());
  cv::Mat map_x, map_y, out;
  UndistortMaps(&map_x, &map_y);
  cv::remap(raw, out, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return out;
}

Eigen::Vector2d RadialTangential::Distort(const Eigen::Vector2d& n) const {
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
          y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y};
}

std::optional<Eigen::Vector2d> RadialTangential::Undistort(const Eigen::Vector2d& distorted) const {
  Eigen::Vector2d n = distorted;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const Eigen::Vector2d error = Distort(n) - distorted;
    if (error.norm() < 1e-13) return n;
    // Numerical Jacobian: cheap and exact enough for a 2x2 Newton step.
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (Distort(n + Eigen::Vector2d(h, 0)) - Distort(n - Eigen::Vector2d(h, 0))) / (2 * h);
    J.col(1) = (Distort(n + Eigen::Vector2d(0, h)) - Distort(n - Eigen::Vector2d(0, h))) / (2 * h);
    if (std::abs(J.determinant()) < 1e-12) return std::nullopt;
    n -= J.inverse() * error;
    if (!n.allFinite() || n.norm() > 1e3) return std::nullopt;
  }
  if ((Distort(n) - distorted).norm() < 1e-9) return n;
  return std::nullopt;
}

OpencvCameraModel::OpencvCameraModel(int width, int height, const Eigen::Matrix3d& K_undistorted,
                                     const Eigen::Matrix3d& K_raw,
                                     const RadialTangential& distortion,
                                     const Pose& image_from_camera)
    : width_(width), height_(height), K_raw_(K_raw), distortion_(distortion) {
  BIPM_CHECK(width > 0 && height > 0 && width <= 20000 && height <= 20000,
             "camera model: bad image size ", width, "x", height);
  K_ = K_undistorted;
  image_from_camera_ = image_from_camera;
}

std::unique_ptr<OpencvCameraModel> OpencvCameraModel::FromYaml(const std::string& path) {
  cv::FileStorage fs;
  try {
    fs.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw InputError(path, Concat("not a valid OpenCV YAML file: ", e.what()));
  }
  if (!fs.isOpened()) throw InputError(path, "cannot open OpenCV camera file");
  int width = 0, height = 0;
  cv::Mat camera_matrix, dist, new_camera_matrix, g;
  try {
    fs["image_width"] >> width;
    fs["image_height"] >> height;
    fs["camera_matrix"] >> camera_matrix;
    fs["distortion_coefficients"] >> dist;
    fs["new_camera_matrix"] >> new_camera_matrix;
    fs["G_camera_image"] >> g;
  } catch (const cv::Exception& e) {
    throw InputError(path, Concat("bad field: ", e.what()));
  }
  if (camera_matrix.rows != 3 || camera_matrix.cols != 3) {
    throw InputError(path, "camera_matrix must be 3x3");
  }
  if (dist.total() < 4 || dist.total() > 5) {
    throw InputError(path, "distortion_coefficients must have 4 or 5 values (k1 k2 p1 p2 [k3])");
  }
  Eigen::Matrix3d K_raw, K_undistorted;
  cv::Mat cm64;
  camera_matrix.convertTo(cm64, CV_64F);
  cv::cv2eigen(cm64, K_raw);
  if (new_camera_matrix.empty()) {
    K_undistorted = K_raw;
  } else {
    cv::Mat nm64;
    new_camera_matrix.convertTo(nm64, CV_64F);
    if (nm64.rows != 3 || nm64.cols != 3) throw InputError(path, "new_camera_matrix must be 3x3");
    cv::cv2eigen(nm64, K_undistorted);
  }
  cv::Mat d64;
  dist.convertTo(d64, CV_64F);
  RadialTangential rt;
  rt.k1 = d64.at<double>(0);
  rt.k2 = d64.at<double>(1);
  rt.p1 = d64.at<double>(2);
  rt.p2 = d64.at<double>(3);
  rt.k3 = d64.total() > 4 ? d64.at<double>(4) : 0.0;
  Pose camera_from_image = RobotcarCameraFromImage();
  if (!g.empty()) {
    if (g.rows != 4 || g.cols != 4) throw InputError(path, "G_camera_image must be 4x4");
    cv::Mat g64;
    g.convertTo(g64, CV_64F);
    Eigen::Matrix4d gm;
    cv::cv2eigen(g64, gm);
    camera_from_image.matrix() = gm;
  }
  if (!K_raw.allFinite() || !K_undistorted.allFinite() || K_raw(0, 0) <= 0 || K_raw(1, 1) <= 0) {
    throw InputError(path, "camera_matrix must be finite with positive focal lengths");
  }
  try {
    return std::make_unique<OpencvCameraModel>(width, height, K_undistorted, K_raw, rt,
                                               camera_from_image.inverse());
  } catch (const Error& e) {
    throw InputError(path, e.what());
  }
}

std::optional<Eigen::Vector2d> OpencvCameraModel::UndistortedToRaw(
    const Eigen::Vector2d& undistorted) const {
  const Eigen::Vector2d normalized((undistorted.x() - K_(0, 2)) / K_(0, 0),
                                   (undistorted.y() - K_(1, 2)) / K_(1, 1));
  // Past the lens's valid field the polynomial folds back; refuse there.
  if (normalized.norm() > 2.0) return std::nullopt;
  const Eigen::Vector2d d = distortion_.Distort(normalized);
  return Eigen::Vector2d(K_raw_(0, 0) * d.x() + K_raw_(0, 1) * d.y() + K_raw_(0, 2),
                         K_raw_(1, 1) * d.y() + K_raw_(1, 2));
}

std::optional<Eigen::Vector2d> OpencvCameraModel::RawToUndistorted(
    const Eigen::Vector2d& raw) const {
  const double yd = (raw.y() - K_raw_(1, 2)) / K_raw_(1, 1);
  const double xd = (raw.x() - K_raw_(0, 2) - K_raw_(0, 1) * yd) / K_raw_(0, 0);
  const auto n = distortion_.Undistort(Eigen::Vector2d(xd, yd));
  if (!n) return std::nullopt;
  return Eigen::Vector2d(K_(0, 0) * n->x() + K_(0, 2), K_(1, 1) * n->y() + K_(1, 2));
}

std::string OpencvCameraModel::Describe() const {
  std::ostringstream out;
  out << "opencv pinhole " << width_ << "x" << height_ << " fx=" << K_(0, 0) << " fy=" << K_(1, 1)
      << " k1=" << distortion_.k1 << " k2=" << distortion_.k2 << " p1=" << distortion_.p1
      << " p2=" << distortion_.p2 << " k3=" << distortion_.k3;
  return out.str();
}

LutCameraModel::LutCameraModel(int width, int height, const Eigen::Matrix3d& K,
                               const Pose& image_from_camera, std::vector<double> lut_x,
                               std::vector<double> lut_y, std::string name)
    : width_(width),
      height_(height),
      lut_x_(std::move(lut_x)),
      lut_y_(std::move(lut_y)),
      name_(std::move(name)) {
  BIPM_CHECK(width > 0 && height > 0, "LUT camera ", name_, ": bad size");
  const size_t n = static_cast<size_t>(width) * static_cast<size_t>(height);
  BIPM_CHECK(lut_x_.size() == n && lut_y_.size() == n, "LUT camera ", name_, ": LUT has ",
             lut_x_.size(), " entries, image ", width, "x", height, " needs ", n);
  K_ = K;
  image_from_camera_ = image_from_camera;
}

std::optional<Eigen::Vector2d> LutCameraModel::UndistortedToRaw(const Eigen::Vector2d& p) const {
  if (!(p.x() >= 0.0 && p.y() >= 0.0 && p.x() <= width_ - 1 && p.y() <= height_ - 1)) {
    return std::nullopt;
  }
  const int u0 = std::min(static_cast<int>(p.x()), width_ - 2);
  const int v0 = std::min(static_cast<int>(p.y()), height_ - 2);
  const double a = p.x() - u0, b = p.y() - v0;
  const size_t i00 = static_cast<size_t>(v0) * width_ + u0;
  const size_t i01 = i00 + 1, i10 = i00 + width_, i11 = i10 + 1;
  const double w00 = (1 - a) * (1 - b), w01 = a * (1 - b), w10 = (1 - a) * b, w11 = a * b;
  return Eigen::Vector2d(
      w00 * lut_x_[i00] + w01 * lut_x_[i01] + w10 * lut_x_[i10] + w11 * lut_x_[i11],
      w00 * lut_y_[i00] + w01 * lut_y_[i01] + w10 * lut_y_[i10] + w11 * lut_y_[i11]);
}

std::optional<Eigen::Vector2d> LutCameraModel::RawToUndistorted(const Eigen::Vector2d& raw) const {
  Eigen::Vector2d p =
      raw.cwiseMax(Eigen::Vector2d(0, 0)).cwiseMin(Eigen::Vector2d(width_ - 1, height_ - 1));
  for (int iteration = 0; iteration < 30; ++iteration) {
    const auto f = UndistortedToRaw(p);
    if (!f) return std::nullopt;
    const Eigen::Vector2d error = *f - raw;
    if (error.norm() < 1e-6) return p;
    const double h = 0.25;
    const auto fx = UndistortedToRaw(p + Eigen::Vector2d(p.x() + h <= width_ - 1 ? h : -h, 0));
    const auto fy = UndistortedToRaw(p + Eigen::Vector2d(0, p.y() + h <= height_ - 1 ? h : -h));
    if (!fx || !fy) return std::nullopt;
    Eigen::Matrix2d J;
    J.col(0) = (*fx - *f) / (p.x() + h <= width_ - 1 ? h : -h);
    J.col(1) = (*fy - *f) / (p.y() + h <= height_ - 1 ? h : -h);
    if (std::abs(J.determinant()) < 1e-9) return std::nullopt;
    p -= J.inverse() * error;
    p = p.cwiseMax(Eigen::Vector2d(0, 0)).cwiseMin(Eigen::Vector2d(width_ - 1, height_ - 1));
  }
  return std::nullopt;
}

std::string LutCameraModel::Describe() const {
  std::ostringstream out;
  out << "robotcar LUT model " << name_ << " " << width_ << "x" << height_ << " fx=" << K_(0, 0)
      << " fy=" << K_(1, 1) << " cx=" << K_(0, 2) << " cy=" << K_(1, 2);
  return out.str();
}

}  // namespace bipm
