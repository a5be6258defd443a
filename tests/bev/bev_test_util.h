// Test cameras and an independent ray-casting renderer of a textured road, so
// the BEV code can be checked against geometry it does not share.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>

#include "camera/camera_model.h"
#include "geometry/pose.h"
#include "geometry/road_plane.h"

namespace bipm::testing {

// 320x240 pinhole with fx = 240 (about 67 deg horizontal FoV, like the XB3's
// narrow camera); distortion as given.
inline std::shared_ptr<OpencvCameraModel> MakeTestCamera(const RadialTangential& distortion = {}) {
  Eigen::Matrix3d K;
  K << 240, 0, 160.3, 0, 240, 120.7, 0, 0, 1;
  return std::make_shared<OpencvCameraModel>(320, 240, K, K, distortion,
                                             RobotcarCameraFromImage().inverse());
}

inline RadialTangential TestBarrel() {
  RadialTangential d;
  d.k1 = -0.25;
  d.k2 = 0.07;
  d.p1 = 0.001;
  d.p2 = -0.0005;
  return d;
}

// The SDK-style LUT of any model (entry = raw position of each undistorted pixel).
inline std::shared_ptr<LutCameraModel> MakeLutCamera(const CameraModel& camera) {
  const int w = camera.width(), h = camera.height();
  std::vector<double> lx(static_cast<size_t>(w) * h), ly(lx.size());
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const auto raw = camera.UndistortedToRaw(Eigen::Vector2d(u, v));
      lx[static_cast<size_t>(v) * w + u] = raw ? raw->x() : -1.0;
      ly[static_cast<size_t>(v) * w + u] = raw ? raw->y() : -1.0;
    }
  }
  return std::make_shared<LutCameraModel>(w, h, camera.K(), camera.image_from_camera(), lx, ly,
                                          "test_lut");
}

// A small grid for 320x240 images: 4..20.0 m ahead, +-4 m, 0.125 m cells
// (128 x 64), with cells that cover many pixels near and far fewer than one.
inline BevGrid TestGrid() {
  BevGrid grid;
  grid.x_min = 4.0;
  grid.x_max = 20.0;
  grid.y_min = -4.0;
  grid.y_max = 4.0;
  grid.resolution = 0.125;
  return grid;
}

inline RoadPlane TestPlane() { return RoadPlane{1.6, -0.06, 0.01}; }

inline uint32_t HashCell(int64_t i, int64_t j) {
  uint64_t h = static_cast<uint64_t>(i) * 0x9E3779B97F4A7C15ULL ^
               static_cast<uint64_t>(j) * 0xC2B2AE3D27D4EB4FULL;
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ULL;
  h ^= h >> 29;
  return static_cast<uint32_t>(h);
}

// Road texture (grey 0..255) at road point (x, y) metres: a lane line, dashed
// line, a zebra, and 2.5 cm asphalt noise, so blur is measurable.
inline double RoadTexture(double x, double y) {
  double value = 90.0;
  const int64_t i = static_cast<int64_t>(std::floor(x / 0.025));
  const int64_t j = static_cast<int64_t>(std::floor(y / 0.025));
  value += (HashCell(i, j) % 61) - 30.0;
  if (std::abs(y + 1.8) < 0.075) value = 230;                                     // solid line
  if (std::abs(y - 1.8) < 0.075 && std::fmod(x + 100.0, 3.0) < 1.5) value = 230;  // dashes
  if (x > 12.0 && x < 15.0 && y > -1.2 && y < 1.2 && std::fmod(y + 100.0, 0.6) < 0.3) {
    value = 220;  // zebra stripes along x
  }
  return value;
}

// Renders the road as the camera sees it in RAW pixels: every raw pixel's
// subpixel samples are undistorted (iteratively), cast as rays and hit with
// the plane. Sky is 200.
inline cv::Mat RenderRoad(const CameraModel& camera, const Pose& vehicle_from_camera,
                          const RoadPlane& plane, int supersample = 3) {
  cv::Mat image(camera.height(), camera.width(), CV_8UC3);
  const Pose road_from_camera = plane.RoadFromVehicle() * vehicle_from_camera;
  for (int v = 0; v < camera.height(); ++v) {
    for (int u = 0; u < camera.width(); ++u) {
      double sum = 0;
      for (int a = 0; a < supersample; ++a) {
        for (int b = 0; b < supersample; ++b) {
          const Eigen::Vector2d raw(u - 0.5 + (b + 0.5) / supersample,
                                    v - 0.5 + (a + 0.5) / supersample);
          const auto und = camera.RawToUndistorted(raw);
          double value = 200.0;
          if (und) {
            const Eigen::Vector3d ray = road_from_camera.linear() * camera.RayFromUndistorted(*und);
            const Eigen::Vector3d origin = road_from_camera.translation();
            if (ray.z() > 1e-9) {
              const double t = -origin.z() / ray.z();
              const Eigen::Vector3d hit = origin + t * ray;
              value = RoadTexture(hit.x(), hit.y());
            }
          }
          sum += value;
        }
      }
      const uint8_t g = static_cast<uint8_t>(std::lround(sum / (supersample * supersample)));
      image.at<cv::Vec3b>(v, u) = cv::Vec3b(g, g, g);
    }
  }
  return image;
}

// The true BEV: each cell's texture averaged over the cell (n x n samples).
inline cv::Mat RenderGroundTruthBev(const BevGrid& grid, int n = 8) {
  cv::Mat bev(grid.rows(), grid.cols(), CV_32FC1);
  for (int r = 0; r < grid.rows(); ++r) {
    for (int c = 0; c < grid.cols(); ++c) {
      double sum = 0;
      for (int a = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
          const Eigen::Vector2d p =
              grid.CellCenter(r - 0.5 + (a + 0.5) / n, c - 0.5 + (b + 0.5) / n);
          sum += RoadTexture(p.x(), p.y());
        }
      }
      bev.at<float>(r, c) = static_cast<float>(sum / (n * n));
    }
  }
  return bev;
}

// PSNR (8-bit peak) of a against b where mask is nonzero; both CV_32FC1.
inline double MaskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  double sse = 0;
  int64_t n = 0;
  for (int r = 0; r < a.rows; ++r) {
    for (int c = 0; c < a.cols; ++c) {
      if (!mask.at<uint8_t>(r, c)) continue;
      const double d = a.at<float>(r, c) - b.at<float>(r, c);
      sse += d * d;
      ++n;
    }
  }
  if (n == 0) return 0;
  return 10.0 * std::log10(255.0 * 255.0 / std::max(sse / n, 1e-12));
}

}  // namespace bipm::testing
