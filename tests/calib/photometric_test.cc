// The Ceres core against a tiny independent renderer: a procedurally
// textured flat road seen by a pinhole camera at several poses.
#include "calib/photometric.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "camera/camera_model.h"
#include "core/error.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::kDeg;

double Hash01(int64_t x, int64_t y, uint64_t seed) {
  uint64_t h = seed ^ (static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ULL) ^
               (static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4FULL);
  h ^= h >> 33;
  h *= 0xFF51AFD7ED558CCDULL;
  h ^= h >> 33;
  return static_cast<double>(h >> 11) / static_cast<double>(1ULL << 53);
}

// Smooth value noise on a lattice of `spacing` metres.
double ValueNoise(double x, double y, double spacing, uint64_t seed) {
  const double gx = x / spacing, gy = y / spacing;
  const double fx = std::floor(gx), fy = std::floor(gy);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  double tx = gx - fx, ty = gy - fy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  const double a = Hash01(ix, iy, seed), b = Hash01(ix + 1, iy, seed);
  const double c = Hash01(ix, iy + 1, seed), d = Hash01(ix + 1, iy + 1, seed);
  return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
}

double RoadTexture(double x, double y) {
  return 0.15 + 0.4 * ValueNoise(x, y, 0.4, 1) + 0.3 * ValueNoise(x, y, 0.13, 2) +
         0.15 * ValueNoise(x, y, 1.5, 3);
}

struct Scene {
  int width = 320, height = 240;
  Eigen::Matrix3d K;
  RoadPlane truth{1.55, -0.06, 0.012};
  Scene() { K << 250, 0, 159.5, 0, 250, 119.5, 0, 0, 1; }
  AlignmentCamera Camera() const {
    AlignmentCamera camera;
    camera.K = K;
    camera.image_from_camera = RobotcarCameraFromImage().inverse();
    camera.width = width;
    camera.height = height;
    return camera;
  }
};

// World = road frame at the start; the vehicle moves in the road plane.
Pose WorldFromVehicle(const Scene& scene, double distance, double yaw_rate) {
  const double yaw = distance * yaw_rate;
  // Position along a circular arc (or a line when yaw_rate = 0).
  double x = distance, y = 0;
  if (std::abs(yaw_rate) > 1e-9) {
    x = std::sin(yaw) / yaw_rate;
    y = (1 - std::cos(yaw)) / yaw_rate;
  }
  return PoseFromXyzRpy(x, y, 0, 0, 0, yaw) * scene.truth.RoadFromVehicle();
}

// Renders the road (3x3 supersampled); `occluder` paints a moving textured
// box over part of the image (a "car" that does not lie on the road).
cv::Mat Render(const Scene& scene, const Pose& world_from_vehicle, int occluder_shift,
               bool textured = true, double camera_yaw = 0.0) {
  cv::Mat image(scene.height, scene.width, CV_32FC1);
  const Eigen::Matrix3d K_inv = scene.K.inverse();
  const Eigen::Matrix3d R =
      world_from_vehicle.linear() * RotationZ(camera_yaw) * RobotcarCameraFromImage().linear();
  const Eigen::Vector3d o = world_from_vehicle.translation();
  for (int v = 0; v < scene.height; ++v) {
    for (int u = 0; u < scene.width; ++u) {
      double sum = 0;
      for (int sv = -1; sv <= 1; ++sv) {
        for (int su = -1; su <= 1; ++su) {
          const Eigen::Vector3d d = R * (K_inv * Eigen::Vector3d(u + su / 3.0, v + sv / 3.0, 1));
          if (d.z() <= 1e-9) {
            sum += 0.8;
            continue;
          }
          const double lambda = -o.z() / d.z();
          const Eigen::Vector3d p = o + lambda * d;
          if (lambda > 80) {
            sum += 0.8;
          } else {
            sum += textured ? RoadTexture(p.x(), p.y()) : 0.4;
          }
        }
      }
      image.at<float>(v, u) = static_cast<float>(sum / 9.0);
    }
  }
  if (occluder_shift >= 0) {
    const int u0 = 40 + occluder_shift, v0 = 130;
    for (int v = v0; v < std::min(scene.height, v0 + 70); ++v) {
      for (int u = u0; u < std::min(scene.width, u0 + 80); ++u) {
        image.at<float>(v, u) = static_cast<float>(0.9 * ValueNoise(u, v, 5.0, 7 + occluder_shift));
      }
    }
  }
  return image;
}

struct Data {
  std::vector<AlignmentFrame> frames;
  std::vector<FramePair> pairs;
};

Data MakeData(const Scene& scene, int num_frames, double step, double yaw_rate, bool occluder,
              bool textured = true, int pair_gap = 2, double camera_yaw = 0.0) {
  Data data;
  for (int i = 0; i < num_frames; ++i) {
    AlignmentFrame frame;
    frame.timestamp = 1000000 + i * 100000;
    frame.world_from_vehicle = WorldFromVehicle(scene, i * step, yaw_rate);
    frame.grey =
        Render(scene, frame.world_from_vehicle, occluder ? 23 * i : -1, textured, camera_yaw);
    data.frames.push_back(frame);
  }
  for (int i = 0; i + pair_gap < num_frames; ++i) data.pairs.push_back({i, i + pair_gap});
  return data;
}

PlaneParameters Perturbed(const RoadPlane& truth) {
  PlaneParameters initial;
  initial.plane = truth;
  initial.plane.height += 0.15;
  initial.plane.pitch += 2 * kDeg;
  initial.plane.roll += 2 * kDeg;
  return initial;
}

TEST(Homography, MatchesPointTransfer) {
  Scene scene;
  const AlignmentCamera camera = scene.Camera();
  PlaneParameters parameters;
  parameters.plane = scene.truth;
  parameters.yaw_offset = 0.01;
  const Pose target_from_reference = PoseFromXyzRpy(-1.5, 0.1, 0.02, 0.001, 0.002, 0.03);
  const Eigen::Matrix3d H =
      TargetFromReferenceHomography(camera, parameters, target_from_reference);
  // Independent: a road point in the reference vehicle frame, projected twice.
  const Pose vehicle_from_camera =
      ApplyYawOffset(camera.vehicle_from_camera, parameters.yaw_offset);
  const Pose vehicle_from_road = scene.truth.VehicleFromRoad();
  for (const auto& road : {Eigen::Vector3d(8, -1, 0), Eigen::Vector3d(12, 2.5, 0)}) {
    const Eigen::Vector3d p_ref = vehicle_from_road * road;
    auto project = [&](const Eigen::Vector3d& p_vehicle) {
      const Eigen::Vector3d x =
          camera.K * (camera.image_from_camera * (vehicle_from_camera.inverse() * p_vehicle));
      return Eigen::Vector2d(x.x() / x.z(), x.y() / x.z());
    };
    const Eigen::Vector2d u_ref = project(p_ref);
    const Eigen::Vector2d u_tgt = project(target_from_reference * p_ref);
    const Eigen::Vector3d h = H * Eigen::Vector3d(u_ref.x(), u_ref.y(), 1);
    EXPECT_NEAR(h.x() / h.z(), u_tgt.x(), 1e-9);
    EXPECT_NEAR(h.y() / h.z(), u_tgt.y(), 1e-9);
  }
}

void ExpectRecovered(const PhotometricResult& result, const RoadPlane& truth) {
  ASSERT_TRUE(result.success) << result.failure;
  EXPECT_NEAR(result.final.plane.height, truth.height, 0.02);
  EXPECT_NEAR(result.final.plane.pitch, truth.pitch, 0.2 * kDeg);
  EXPECT_NEAR(result.final.plane.roll, truth.roll, 0.2 * kDeg);
  EXPECT_LT(result.final_cost, result.initial_cost);
  EXPECT_GT(result.stddev[0], 0.0);
  EXPECT_LT(result.stddev[0], 0.02);
}

TEST(AlignRoadPlane, RecoversPlaneFromPerturbedStart) {
  Scene scene;
  const Data data = MakeData(scene, 7, 1.0, 0.02, false);
  PhotometricOptions options;
  options.threads = 2;
  const PhotometricResult result =
      AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth), options);
  ExpectRecovered(result, scene.truth);
}

TEST(AlignRoadPlane, RobustToMovingOccluder) {
  Scene scene;
  const Data data = MakeData(scene, 7, 1.0, 0.02, true);
  PhotometricOptions options;
  options.threads = 2;
  const PhotometricResult result =
      AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth), options);
  ExpectRecovered(result, scene.truth);
}

TEST(AlignRoadPlane, EstimatesCameraYawOffset) {
  // The camera is turned 1.5 deg to the right of the driving direction.
  Scene scene;
  const double yaw = 1.5 * kDeg;
  const Data data = MakeData(scene, 7, 1.0, 0.03, false, true, 2, yaw);
  PhotometricOptions options;
  options.threads = 2;
  options.estimate_yaw = true;
  const PhotometricResult result =
      AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth), options);
  ExpectRecovered(result, scene.truth);
  EXPECT_NEAR(result.final.yaw_offset, yaw, 0.2 * kDeg);
  EXPECT_GT(result.stddev[3], 0.0);
  // Ignoring the offset leaves a worse fit.
  options.estimate_yaw = false;
  const PhotometricResult fixed =
      AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth), options);
  ASSERT_TRUE(fixed.success) << fixed.failure;
  EXPECT_GT(fixed.final_rms, result.final_rms);
}

TEST(AlignRoadPlane, StationaryVehicleFails) {
  Scene scene;
  const Data data = MakeData(scene, 4, 0.0, 0.0, false);
  PhotometricOptions options;
  const PhotometricResult result =
      AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth), options);
  EXPECT_FALSE(result.success);
  EXPECT_NE(result.failure.find("cannot determine"), std::string::npos) << result.failure;
}

TEST(AlignRoadPlane, UntexturedRoadFails) {
  Scene scene;
  const Data data = MakeData(scene, 5, 1.0, 0.0, false, /*textured=*/false);
  PhotometricOptions options;
  const PhotometricResult result =
      AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth), options);
  EXPECT_FALSE(result.success);
  EXPECT_NE(result.failure.find("too few textured road pixels"), std::string::npos)
      << result.failure;
}

TEST(AlignRoadPlane, RejectsBadInput) {
  Scene scene;
  Data data = MakeData(scene, 3, 1.0, 0.0, false);
  data.pairs = {{0, 5}};
  EXPECT_THROW(AlignRoadPlane(data.frames, data.pairs, scene.Camera(), Perturbed(scene.truth),
                              PhotometricOptions()),
               Error);
  PhotometricOptions bad;
  bad.loss = "l2";
  EXPECT_THROW(bad.Validate(), Error);
}

}  // namespace
}  // namespace bipm
