// Photometric road-plane alignment: the Ceres core of `bipm calibrate`.
//
// With the ego-motion known (VO), a road pixel u of a reference frame j lies
// on the road plane; its 3D point, moved into a later frame k and projected,
// must show the same grey level there. The residual
//   r(u) = exp(a_jk) * I_k(project(T_kj * intersect(ray_j(u), plane))) + b_jk - I_j(u)
// is minimised over the plane (height, pitch, roll of the vehicle frame above
// the road, lib/geometry/road_plane.h), optionally a small yaw offset of the
// camera about the vehicle z axis, and a per-pair exposure gain/bias (a, b).
// Height is observable only through the metric VO translation, pitch and roll
// through the perspective.
//
// Images are undistorted (pinhole K), so the lens is handled once, outside
// the optimisation. I_k is interpolated with ceres::BiCubicInterpolator and
// differentiated with Jets; each pixel is its own residual block so that the
// robust loss down-weights single pixels (moving objects, non-road texture).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/option_fields.h"
#include "geometry/pose.h"
#include "geometry/road_plane.h"

namespace bipm {

// One frame ready for alignment.
struct AlignmentFrame {
  int64_t timestamp = 0;
  cv::Mat grey;  // undistorted image, CV_32FC1, grey levels in [0, 1]
  Pose world_from_vehicle = Pose::Identity();
};

// Indices into the frame list; target is the later frame.
struct FramePair {
  int reference = 0;
  int target = 0;
};

// What the alignment estimates.
struct PlaneParameters {
  RoadPlane plane;
  // Rotation of the camera about the vehicle z axis (radians), applied as
  // vehicle_from_camera' = [Rz(yaw_offset) * R_vc | t_vc].
  double yaw_offset = 0.0;
};

// The camera at full resolution, in undistorted pixels.
struct AlignmentCamera {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // undistorted intrinsics
  Pose image_from_camera = Pose::Identity();        // optical frame from camera frame
  Pose vehicle_from_camera = Pose::Identity();
  int width = 0;
  int height = 0;
  // CV_8UC1 width x height in undistorted pixels, nonzero = may be used
  // (outside the ego vehicle and the lens' valid area). Empty = all usable.
  cv::Mat usable_mask;
};

struct PhotometricOptions {
  // Coarse-to-fine: image pyramid levels (1 = full resolution only). Default 3.
  int pyramid_levels = 3;
  // Levels finer than this are skipped (0 = solve up to full resolution). Default 0.
  int finest_level = 0;
  // Pixel selection grid: at most one pixel per cell of each level, the one
  // with the strongest gradient. The cell is cell_size pixels at full
  // resolution and shrinks with the level (never below 2), so that coarse
  // levels keep enough pixels. Default 6.
  int cell_size = 6;
  // At most this many pixels per pair and level (strongest gradients kept). Default 1500.
  int max_pixels_per_pair = 1500;
  // Minimum grey-level gradient magnitude (per pixel of the level, of [0,1]
  // grey levels) for a pixel to be used. Default 0.01.
  double min_gradient = 0.01;
  // ... and at least this many times the image noise (the sigma of the
  // reference frame's level, estimated robustly from its Laplacian), so that
  // at night or on untextured road sensor noise is not taken for texture.
  // 0 = off. Default 3.
  double min_gradient_snr = 3.0;
  // Road region (vehicle frame, metres) a reference pixel's plane point must
  // lie in: forward distance and lateral half-width. Defaults 3, 20, 6.
  double min_forward = 3.0;
  double max_forward = 20.0;
  double max_lateral = 6.0;
  // Pixels whose reprojection lands within this many level pixels of the
  // image border are not used. Default 4.
  double border_margin = 4.0;
  // Search region around the initial values (solver bounds): |height change|
  // and |pitch, roll, yaw change|. An estimate on the bound is a failure.
  // Defaults 0.5 m, 6 deg.
  double max_height_change = 0.5;
  double max_angle_change_deg = 6.0;
  // Robust loss: "cauchy" (default, redescending: ignores moving objects) or "huber".
  std::string loss = "cauchy";
  // Loss scale in grey levels of [0, 1]. Default 0.05.
  double loss_scale = 0.05;
  // Estimate the yaw offset too. Default false.
  bool estimate_yaw = false;
  // Estimate a per-pair exposure gain and bias. Default true.
  bool estimate_exposure = true;
  // Ceres iterations per level. Default 50.
  int max_iterations = 50;
  // Ceres threads (Solver::Options::num_threads). Default 1.
  int threads = 1;
  // Failure thresholds: fewer pixels than this in total at the finest level,
  // or fewer usable pairs (each with >= min_pixels_per_pair pixels), means
  // the data cannot determine the plane. Defaults 1000, 2, 100.
  int min_total_pixels = 1000;
  int min_pairs = 2;
  int min_pixels_per_pair = 100;
  // Failure thresholds on the estimated standard deviations. Defaults 0.05 m, 0.5 deg.
  double max_height_stddev = 0.05;
  double max_angle_stddev_deg = 0.5;

  // The one list of the fields (core/option_fields.h), in the order of the
  // options block of `bipm calibrate`'s report; the flags are calibrate's.
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("pyramid_levels", pyramid_levels, "Image pyramid levels").Range(1, 6));
    visit(Field("finest_level", finest_level, "Levels finer than this are skipped").Range(0, 5));
    visit(Field("cell_size", cell_size, "Pixel selection cell at full resolution, pixels")
              .Range(1, 64));
    visit(Field("max_pixels_per_pair", max_pixels_per_pair, "Road pixels per pair and level")
              .Flag("--max-pixels")
              .Range(10, 1e6));
    visit(Field("min_gradient", min_gradient,
                "Weakest grey-level gradient of a used pixel (per pixel, [0, 1] grey)")
              .Range(0, 1e6));
    visit(Field("min_gradient_snr", min_gradient_snr,
                "... and at least this many times the image noise (0 = off)")
              .Range(0, 100));
    visit(Field("min_forward", min_forward, "Nearest road point used, metres ahead").Range(0, 1e6));
    visit(Field("max_forward", max_forward, "Farthest road point used, metres ahead")
              .Flag("--max-range")
              .Range(0, 1e6));
    visit(Field("max_lateral", max_lateral, "Road half-width used, metres").OpenRange(0, 1e6));
    visit(Field("border_margin", border_margin, "Unused image border, pixels of the level")
              .Range(0, 1e6));
    visit(Field("max_height_change", max_height_change, "Solver bound on the height change, m")
              .OpenRange(0, 1e6));
    visit(Field("max_angle_change_deg", max_angle_change_deg,
                "Solver bound on the pitch, roll and yaw change, degrees")
              .OpenRange(0, 45));
    visit(Field("loss", loss, "Robust loss: cauchy|huber").Check([](const std::string& l) {
      BIPM_CHECK(l == "cauchy" || l == "huber", "must be cauchy|huber, got '", l, "'");
    }));
    visit(Field("loss_scale", loss_scale, "Robust loss scale, grey levels of [0, 1]")
              .OpenRange(0, 1e6));
    visit(Field("estimate_yaw", estimate_yaw, "Also estimate the yaw offset"));
    visit(Field("estimate_exposure", estimate_exposure, "Per-pair exposure gain and bias")
              .Flag("--no-estimate-exposure"));
    visit(Field("max_iterations", max_iterations, "Ceres iterations per level").Range(1, 1000));
    visit(Field("threads", threads, "Ceres threads").Role(FieldRole::kRun).Range(1, 1024));
    visit(Field("min_total_pixels", min_total_pixels,
                "Fail with fewer road pixels at the finest level")
              .Range(1, 1e9));
    visit(Field("min_pairs", min_pairs, "Fail with fewer usable pairs").Range(1, 1e9));
    visit(Field("min_pixels_per_pair", min_pixels_per_pair, "Pixels of a usable pair at least")
              .Range(1, 1e9));
    visit(Field("max_height_stddev", max_height_stddev, "Fail above this height std dev, m")
              .OpenRange(0, 1e6));
    visit(Field("max_angle_stddev_deg", max_angle_stddev_deg,
                "Fail above this pitch/roll std dev, degrees")
              .OpenRange(0, 1e6));
  }
  // Throws Error naming the field ("calibrate: --max-pixels ...").
  void Validate() const;
};

struct LevelSummary {
  int level = 0;
  int num_pairs = 0;  // pairs with enough pixels at this level
  int num_residuals = 0;
  double initial_cost = 0;  // Ceres cost (0.5 * sum of robustified squares)
  double final_cost = 0;
  int iterations = 0;
  PlaneParameters estimate;
};

struct PhotometricResult {
  bool success = false;
  std::string failure;  // why the data cannot determine the plane (when !success)
  PlaneParameters initial;
  PlaneParameters final;
  // Finest level, same residuals, at the initial and the final parameters.
  double initial_cost = 0;
  double final_cost = 0;
  // RMS of the raw (non-robustified) residuals over the same set, grey levels.
  double initial_rms = 0;
  double final_rms = 0;
  // Raw residual rms at the finest level if the frames had not moved (same
  // pixel in both): at or below final_rms, the texture moves with the camera.
  double static_rms = 0;
  int num_residuals = 0;
  int num_pairs_used = 0;
  // Standard deviations of height (m), pitch, roll, yaw offset (rad; yaw 0
  // when not estimated) from ceres::Covariance, scaled by the residual
  // variance 2*cost/(N - parameters). Optimistic: neighbouring pixels are
  // not independent.
  std::array<double, 4> stddev = {0, 0, 0, 0};
  std::vector<LevelSummary> levels;
  double seconds = 0;
};

// Runs the coarse-to-fine alignment. Never throws for data that cannot
// determine the plane (returns success = false with a reason); throws Error
// for invalid arguments (bad options, image sizes, pair indices).
PhotometricResult AlignRoadPlane(const std::vector<AlignmentFrame>& frames,
                                 const std::vector<FramePair>& pairs, const AlignmentCamera& camera,
                                 const PlaneParameters& initial, const PhotometricOptions& options);

// vehicle_from_camera with the yaw offset applied (see PlaneParameters).
Pose ApplyYawOffset(const Pose& vehicle_from_camera, double yaw_offset);

// Full-resolution homography mapping undistorted pixels of the reference
// frame to undistorted pixels of the target frame through the road plane
// (for overlays and tests): p_target ~ H * p_reference.
Eigen::Matrix3d TargetFromReferenceHomography(const AlignmentCamera& camera,
                                              const PlaneParameters& parameters,
                                              const Pose& target_from_reference_vehicle);

}  // namespace bipm
