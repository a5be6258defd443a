#include "calib/photometric.h"

#include <ceres/ceres.h>
#include <ceres/cubic_interpolation.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <opencv2/imgproc.hpp>

#include "bev/photometric_core.h"
#include "core/error.h"
#include "core/log.h"

namespace bipm {
namespace {

using Interpolator = ceres::BiCubicInterpolator<ceres::Grid2D<float, 1>>;

// Fixed geometry of one pair at one pyramid level (all doubles; the plane
// and the yaw offset are the only unknowns).
struct PairGeometry {
  Eigen::Matrix3d R_vc;  // vehicle_from_camera rotation (before the yaw offset)
  Eigen::Vector3d t_vc;  // camera centre in the vehicle frame
  Eigen::Matrix3d R_kj;  // target_from_reference vehicle rotation
  Eigen::Vector3d t_kj;
  Eigen::Matrix3d image_from_camera_vehicle;  // R_ic * R_vc^T
  double fx, fy, cx, cy;
  int width, height;
};

// Road-plane transfer of a reference ray into target pixel coordinates.
// ray_in_vehicle_unrotated = R_vc * ray_in_camera. Returns false where the
// ray misses the road or the point is behind the target camera.
template <typename T>
bool TransferThroughPlane(const PairGeometry& g, const Eigen::Vector3d& ray_in_vehicle_unrotated,
                          const T* plane, const T* yaw, T* u, T* v, T* point_in_reference) {
  using std::cos;
  using std::sin;
  const T sp = sin(plane[1]), cp = cos(plane[1]);
  const T sr = sin(plane[2]), cr = cos(plane[2]);
  // Road normal (down) in the vehicle frame: third row of Ry(pitch) * Rx(roll).
  const T n[3] = {-sp, cp * sr, cp * cr};
  const T cz = cos(yaw[0]), sz = sin(yaw[0]);
  const Eigen::Vector3d& e = ray_in_vehicle_unrotated;
  const T d[3] = {cz * e[0] - sz * e[1], sz * e[0] + cz * e[1], T(e[2])};
  const T n_dot_d = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
  if (!(n_dot_d > T(1e-6))) return false;
  const T n_dot_o = n[0] * g.t_vc[0] + n[1] * g.t_vc[1] + n[2] * g.t_vc[2];
  const T lambda = (plane[0] - n_dot_o) / n_dot_d;
  if (!(lambda > T(0))) return false;
  T p[3];
  for (int i = 0; i < 3; ++i) p[i] = g.t_vc[i] + lambda * d[i];
  if (point_in_reference != nullptr) {
    for (int i = 0; i < 3; ++i) point_in_reference[i] = p[i];
  }
  T q[3];
  for (int i = 0; i < 3; ++i) {
    q[i] = g.R_kj(i, 0) * p[0] + g.R_kj(i, 1) * p[1] + g.R_kj(i, 2) * p[2] + g.t_kj[i] - g.t_vc[i];
  }
  // Undo the yaw offset: Rz^T * q.
  const T w[3] = {cz * q[0] + sz * q[1], -sz * q[0] + cz * q[1], q[2]};
  const Eigen::Matrix3d& M = g.image_from_camera_vehicle;
  T x[3];
  for (int i = 0; i < 3; ++i) x[i] = M(i, 0) * w[0] + M(i, 1) * w[1] + M(i, 2) * w[2];
  if (!(x[2] > T(0.1))) return false;
  *u = g.fx * x[0] / x[2] + g.cx;
  *v = g.fy * x[1] / x[2] + g.cy;
  return true;
}

struct PhotometricResidual {
  const PairGeometry* geometry;
  const Interpolator* target;
  Eigen::Vector3d ray;  // R_vc * ray_in_camera
  double reference_value;

  template <typename T>
  bool operator()(const T* plane, const T* yaw, const T* exposure, T* residual) const {
    T u, v;
    const bool ok =
        TransferThroughPlane(*geometry, ray, plane, yaw, &u, &v, static_cast<T*>(nullptr));
    // A pixel that leaves the image drops out (zero residual, zero gradient);
    // selection margins keep this rare.
    if (!ok || !(u >= T(0)) || !(v >= T(0)) || !(u <= T(geometry->width - 1)) ||
        !(v <= T(geometry->height - 1))) {
      residual[0] = T(0);
      return true;
    }
    T value;
    target->Evaluate(v, u, &value);
    using std::exp;
    residual[0] = exp(exposure[0]) * value + exposure[1] - T(reference_value);
    return true;
  }
};

struct Sample {
  Eigen::Vector3d ray;
  double value;
  float gradient;
  int index;  // v * width + u, for a deterministic order
};

struct Level {
  std::vector<cv::Mat> grey;       // per frame, CV_32FC1, continuous
  std::vector<cv::Mat> gradient;   // per frame, CV_32FC1
  std::vector<NoiseLevels> noise;  // per frame: noise sigma by brightness (grey of [0, 1])
  cv::Mat mask;                    // CV_8UC1
  Eigen::Matrix3d K;
  int width = 0, height = 0;
  int index = 0;  // pyramid level, 0 = full resolution
};

std::vector<Level> BuildPyramid(const std::vector<AlignmentFrame>& frames,
                                const AlignmentCamera& camera, int levels) {
  std::vector<Level> pyramid(levels);
  cv::Mat full_mask = camera.usable_mask.empty()
                          ? cv::Mat(camera.height, camera.width, CV_8UC1, cv::Scalar(255))
                          : camera.usable_mask;
  for (int l = 0; l < levels; ++l) {
    Level& level = pyramid[l];
    level.index = l;
    level.grey.resize(frames.size());
    level.gradient.resize(frames.size());
    level.noise.resize(frames.size());
    const double scale = std::ldexp(1.0, -l);
    // cv::pyrDown keeps pixel centre 2x of the finer level at x of the coarser one.
    level.K = camera.K;
    level.K.row(0) *= scale;
    level.K.row(1) *= scale;
    // A level pixel is usable when its whole footprint in the full image is.
    const int radius = (1 << l) + 1;
    cv::Mat eroded;
    cv::erode(full_mask, eroded,
              cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * radius + 1, 2 * radius + 1)),
              cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
    level.width = (camera.width + (1 << l) - 1) >> l;
    level.height = (camera.height + (1 << l) - 1) >> l;
    level.mask = cv::Mat(level.height, level.width, CV_8UC1, cv::Scalar(0));
    for (int v = 0; v < level.height; ++v) {
      for (int u = 0; u < level.width; ++u) {
        const int fu = u << l, fv = v << l;
        if (fu < camera.width && fv < camera.height) {
          level.mask.at<uint8_t>(v, u) = eroded.at<uint8_t>(fv, fu);
        }
      }
    }
  }
  tbb::parallel_for(size_t{0}, frames.size(), [&](size_t f) {
    cv::Mat current = frames[f].grey;
    for (int l = 0; l < levels; ++l) {
      if (l > 0) {
        cv::Mat down;
        cv::pyrDown(current, down, cv::Size(pyramid[l].width, pyramid[l].height));
        current = down;
      }
      pyramid[l].grey[f] = current.isContinuous() ? current : current.clone();
      pyramid[l].gradient[f] = GradientMagnitude(current);
      pyramid[l].noise[f] = EstimateNoiseLevels(pyramid[l].grey[f], pyramid[l].mask);
    }
  });
  return pyramid;
}

PairGeometry MakeGeometry(const AlignmentCamera& camera, const Level& level,
                          const Pose& target_from_reference) {
  PairGeometry g;
  g.R_vc = camera.vehicle_from_camera.linear();
  g.t_vc = camera.vehicle_from_camera.translation();
  g.R_kj = target_from_reference.linear();
  g.t_kj = target_from_reference.translation();
  g.image_from_camera_vehicle = camera.image_from_camera.linear() * g.R_vc.transpose();
  g.fx = level.K(0, 0);
  g.fy = level.K(1, 1);
  g.cx = level.K(0, 2);
  g.cy = level.K(1, 2);
  g.width = level.width;
  g.height = level.height;
  return g;
}

// Picks the strongest-gradient usable road pixel of every cell.
std::vector<Sample> SelectPixels(const Level& level, int reference, const PairGeometry& g,
                                 const AlignmentCamera& camera, const PlaneParameters& estimate,
                                 const PhotometricOptions& options) {
  const cv::Mat& grey = level.grey[reference];
  const cv::Mat& gradient = level.gradient[reference];
  const Eigen::Matrix3d K_inv = level.K.inverse();
  const Eigen::Matrix3d camera_from_image = camera.image_from_camera.linear().transpose();
  const double plane[3] = {estimate.plane.height, estimate.plane.pitch, estimate.plane.roll};
  const double yaw[1] = {estimate.yaw_offset};
  const double margin = options.border_margin;
  const int cell = std::max(2, options.cell_size >> level.index);
  const NoiseLevels& noise = level.noise[reference];
  const float snr = static_cast<float>(options.min_gradient_snr);
  const float floor_gradient = static_cast<float>(options.min_gradient);
  std::vector<Sample> samples;
  for (int cv0 = 1; cv0 < level.height - 1; cv0 += cell) {
    for (int cu0 = 1; cu0 < level.width - 1; cu0 += cell) {
      Sample best;
      best.gradient = floor_gradient;
      bool found = false;
      for (int v = cv0; v < std::min(cv0 + cell, level.height - 1); ++v) {
        for (int u = cu0; u < std::min(cu0 + cell, level.width - 1); ++u) {
          const float grad = gradient.at<float>(v, u);
          if (!(grad >= best.gradient) || (found && grad == best.gradient)) continue;
          if (grad < snr * noise[NoiseBin(grey.at<float>(v, u))]) continue;
          if (level.mask.at<uint8_t>(v, u) == 0) continue;
          const Eigen::Vector3d ray =
              g.R_vc * (camera_from_image * (K_inv * Eigen::Vector3d(u, v, 1.0))).normalized();
          double tu, tv, p[3];
          if (!TransferThroughPlane(g, ray, plane, yaw, &tu, &tv, p)) continue;
          if (p[0] < options.min_forward || p[0] > options.max_forward ||
              std::abs(p[1]) > options.max_lateral) {
            continue;
          }
          if (tu < margin || tv < margin || tu > level.width - 1 - margin ||
              tv > level.height - 1 - margin) {
            continue;
          }
          if (level.mask.at<uint8_t>(static_cast<int>(std::lround(tv)),
                                     static_cast<int>(std::lround(tu))) == 0) {
            continue;
          }
          best = {ray, grey.at<float>(v, u), grad, v * level.width + u};
          found = true;
        }
      }
      if (found) samples.push_back(best);
    }
  }
  if (static_cast<int>(samples.size()) > options.max_pixels_per_pair) {
    std::stable_sort(samples.begin(), samples.end(),
                     [](const Sample& a, const Sample& b) { return a.gradient > b.gradient; });
    samples.resize(options.max_pixels_per_pair);
    std::sort(samples.begin(), samples.end(),
              [](const Sample& a, const Sample& b) { return a.index < b.index; });
  }
  return samples;
}

// One level's least-squares problem; owns everything Ceres points into.
struct LevelProblem {
  std::vector<PairGeometry> geometry;
  std::vector<std::unique_ptr<ceres::Grid2D<float, 1>>> grids;
  std::vector<std::unique_ptr<Interpolator>> interpolators;
  std::unique_ptr<ceres::LossFunction> loss;
  std::unique_ptr<ceres::Problem> problem;
  std::vector<int> pair_residuals;
  int num_residuals = 0;
  int num_pairs = 0;
};

// Stamps the wall time on a result on its way out.
PhotometricResult Finished(PhotometricResult result, std::chrono::steady_clock::time_point start) {
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

// Argument errors (throws Error): the options, the initial plane, the image
// sizes, the pair indices.
void CheckAlignmentInputs(const std::vector<AlignmentFrame>& frames,
                          const std::vector<FramePair>& pairs, const AlignmentCamera& camera,
                          const PlaneParameters& initial, const PhotometricOptions& options) {
  options.Validate();
  initial.plane.Validate();
  BIPM_CHECK(camera.width > 0 && camera.height > 0, "calibrate: bad camera size");
  BIPM_CHECK(camera.usable_mask.empty() ||
                 (camera.usable_mask.type() == CV_8UC1 && camera.usable_mask.cols == camera.width &&
                  camera.usable_mask.rows == camera.height),
             "calibrate: usable mask must be CV_8UC1 of the camera size");
  for (const auto& frame : frames) {
    BIPM_CHECK(frame.grey.type() == CV_32FC1 && frame.grey.cols == camera.width &&
                   frame.grey.rows == camera.height,
               "calibrate: frame ", frame.timestamp, " is not a CV_32FC1 ", camera.width, "x",
               camera.height, " image");
  }
  for (const auto& pair : pairs) {
    BIPM_CHECK(pair.reference >= 0 && pair.target >= 0 &&
                   pair.reference < static_cast<int>(frames.size()) &&
                   pair.target < static_cast<int>(frames.size()) && pair.reference != pair.target,
               "calibrate: bad frame pair (", pair.reference, ", ", pair.target, ")");
  }
}

// The search region around the initial values: solver bounds of height,
// pitch, roll and yaw offset (in this order), where the plane model makes
// sense; an estimate on a bound is a failure.
struct SearchBounds {
  double lower[4];
  double upper[4];
};

SearchBounds MakeSearchBounds(const PlaneParameters& initial, const PhotometricOptions& options) {
  const double max_angle_change = options.max_angle_change_deg * M_PI / 180.0;
  return {{std::max(0.1, initial.plane.height - options.max_height_change),
           initial.plane.pitch - max_angle_change, initial.plane.roll - max_angle_change,
           initial.yaw_offset - max_angle_change},
          {initial.plane.height + options.max_height_change, initial.plane.pitch + max_angle_change,
           initial.plane.roll + max_angle_change, initial.yaw_offset + max_angle_change}};
}

// Why a plane that aligns the frames no better than leaving them unmoved
// cannot be trusted.
std::string StaticExplanation(const PhotometricResult& result) {
  return Concat("the frames agree better unmoved, rms grey ", result.static_rms,
                ", than through the best plane, ", result.final_rms,
                ": the image structure moves with the camera, not with the road: a headlight "
                "pattern at night, lens dirt, or too little road texture");
}

// The coarse-to-fine solve. Owns the parameter blocks Ceres optimises in
// place: every level's problem points into them, and the finest level's
// problem is kept for the covariance.
class PlaneAligner {
 public:
  PlaneAligner(const std::vector<AlignmentFrame>& frames, const std::vector<FramePair>& pairs,
               const AlignmentCamera& camera, const PlaneParameters& initial,
               const PhotometricOptions& options)
      : frames_(frames),
        pairs_(pairs),
        camera_(camera),
        initial_(initial),
        options_(options),
        bounds_(MakeSearchBounds(initial, options)),
        pyramid_(BuildPyramid(frames, camera, options.pyramid_levels)),
        estimate_(initial),
        plane_block_{initial.plane.height, initial.plane.pitch, initial.plane.roll},
        yaw_block_{initial.yaw_offset},
        exposure_(pairs.size(), {0.0, 0.0}) {}

  // Fills *result; returns why the data cannot determine the plane, or "".
  std::string Run(PhotometricResult* result) {
    for (int l = options_.pyramid_levels - 1; l >= options_.finest_level; --l) {
      const std::string failure = SolveLevel(l, result);
      if (!failure.empty()) return failure;
    }
    result->final = estimate_;
    BIPM_CHECK(finest_ != nullptr, "calibrate: internal error: no finest level");
    std::string failure = BoundFailure(*result);
    if (!failure.empty()) return failure;
    // Inside the bounds too: a plane that aligns the frames no better than
    // leaving them unmoved was fitted to structure that moves with the camera
    // (with the sharper Malvar demosaicing a textureless night no longer runs
    // into the bound, it settles on a wrong plane).
    if (result->static_rms <= result->final_rms) {
      return "the data cannot determine the plane: " + StaticExplanation(*result);
    }
    failure = EstimateStddev(result);
    if (!failure.empty()) return failure;
    try {
      result->final.plane.Validate();
    } catch (const Error& e) {
      return Concat("the estimate is implausible: ", e.what());
    }
    return "";
  }

 private:
  // Selects the pixels of every pair at pyramid level l, builds and solves
  // its problem from the current estimate. A level without usable pixels is
  // skipped, except the finest, which must have enough.
  std::string SolveLevel(int l, PhotometricResult* result) {
    const Level& level = pyramid_[l];
    const bool is_finest = l == options_.finest_level;
    auto lp = std::make_unique<LevelProblem>();
    const std::vector<std::vector<Sample>> samples = SelectSamples(level, lp.get());
    if (is_finest) result->static_rms = StaticRms(level, samples);
    BuildProblem(l, level, samples, lp.get());
    if (is_finest &&
        (lp->num_residuals < options_.min_total_pixels || lp->num_pairs < options_.min_pairs)) {
      return Concat("too few textured road pixels: ", lp->num_residuals, " in ", lp->num_pairs,
                    " usable pairs (need ", options_.min_total_pixels, " in ", options_.min_pairs,
                    "); the data cannot determine the plane (untextured road, night, "
                    "or too little of the road in view?)");
    }
    if (lp->num_pairs == 0) {
      LogInfo("calibrate: level ", l, ": no usable pixels, skipped");
      return "";
    }
    if (is_finest) MeasureInitialCost(lp.get(), result);
    ceres::Solver::Summary ceres_summary;
    Solve(lp.get(), &ceres_summary);
    if (!ceres_summary.IsSolutionUsable()) {
      return Concat("Ceres failed at pyramid level ", l, ": ", ceres_summary.message);
    }
    RecordLevel(l, level, *lp, ceres_summary, result);
    if (is_finest) {
      result->final_cost = ceres_summary.final_cost;
      result->final_rms = RawRms(lp->problem.get());
      result->num_residuals = lp->num_residuals;
      result->num_pairs_used = lp->num_pairs;
      finest_ = std::move(lp);
    }
    return "";
  }

  // Each pair's geometry at this level (into lp) and its pixels, selected
  // with the current estimate.
  std::vector<std::vector<Sample>> SelectSamples(const Level& level, LevelProblem* lp) const {
    lp->geometry.resize(pairs_.size());
    std::vector<std::vector<Sample>> samples(pairs_.size());
    tbb::parallel_for(size_t{0}, pairs_.size(), [&](size_t p) {
      const Pose target_from_reference = frames_[pairs_[p].target].world_from_vehicle.inverse() *
                                         frames_[pairs_[p].reference].world_from_vehicle;
      lp->geometry[p] = MakeGeometry(camera_, level, target_from_reference);
      samples[p] =
          SelectPixels(level, pairs_[p].reference, lp->geometry[p], camera_, estimate_, options_);
    });
    return samples;
  }

  // The residual if nothing moved between the frames: texture that moves
  // with the camera (a headlight pattern at night, lens dirt) matches
  // better this way than through any road plane.
  double StaticRms(const Level& level, const std::vector<std::vector<Sample>>& samples) const {
    double sum = 0.0;
    int64_t count = 0;
    for (size_t p = 0; p < pairs_.size(); ++p) {
      const cv::Mat& target = level.grey[pairs_[p].target];
      for (const Sample& s : samples[p]) {
        const double d = target.at<float>(s.index / level.width, s.index % level.width) - s.value;
        sum += d * d;
        ++count;
      }
    }
    return count > 0 ? std::sqrt(sum / count) : 0.0;
  }

  // The level's problem: the plane and yaw blocks within the search region,
  // and every pair with enough pixels (fewer are needed at coarse levels).
  void BuildProblem(int l, const Level& level, const std::vector<std::vector<Sample>>& samples,
                    LevelProblem* lp) {
    lp->grids.resize(frames_.size());
    lp->interpolators.resize(frames_.size());
    lp->loss = MakeRobustLoss(options_.loss, options_.loss_scale);
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    lp->problem = std::make_unique<ceres::Problem>(problem_options);
    lp->problem->AddParameterBlock(plane_block_, 3);
    lp->problem->AddParameterBlock(yaw_block_, 1);
    if (!options_.estimate_yaw) lp->problem->SetParameterBlockConstant(yaw_block_);
    // Keep the solver inside the region where the plane model makes sense.
    for (int i = 0; i < 3; ++i) {
      lp->problem->SetParameterLowerBound(plane_block_, i, bounds_.lower[i]);
      lp->problem->SetParameterUpperBound(plane_block_, i, bounds_.upper[i]);
    }
    lp->problem->SetParameterLowerBound(yaw_block_, 0, bounds_.lower[3]);
    lp->problem->SetParameterUpperBound(yaw_block_, 0, bounds_.upper[3]);
    const int min_pixels =
        l == options_.finest_level
            ? options_.min_pixels_per_pair
            : std::max(10, options_.min_pixels_per_pair >> (2 * (l - options_.finest_level)));
    lp->pair_residuals.assign(pairs_.size(), 0);
    for (size_t p = 0; p < pairs_.size(); ++p) {
      if (static_cast<int>(samples[p].size()) < min_pixels) continue;
      AddPair(p, level, samples[p], lp);
    }
  }

  // Pair p's exposure block and one residual block per pixel, against the
  // interpolated target frame.
  void AddPair(size_t p, const Level& level, const std::vector<Sample>& samples, LevelProblem* lp) {
    const int target = pairs_[p].target;
    if (!lp->interpolators[target]) {
      const cv::Mat& image = level.grey[target];
      lp->grids[target] = std::make_unique<ceres::Grid2D<float, 1>>(image.ptr<float>(), 0,
                                                                    image.rows, 0, image.cols);
      lp->interpolators[target] = std::make_unique<Interpolator>(*lp->grids[target]);
    }
    double* exposure = exposure_[p].data();
    lp->problem->AddParameterBlock(exposure, 2);
    if (!options_.estimate_exposure) {
      lp->problem->SetParameterBlockConstant(exposure);
    } else {
      // Log gain within [1/e, e], bias within half the grey range: keeps a
      // pair seen mostly through outliers from "explaining" them by exposure.
      lp->problem->SetParameterLowerBound(exposure, 0, -1.0);
      lp->problem->SetParameterUpperBound(exposure, 0, 1.0);
      lp->problem->SetParameterLowerBound(exposure, 1, -0.5);
      lp->problem->SetParameterUpperBound(exposure, 1, 0.5);
    }
    for (const Sample& s : samples) {
      auto* cost =
          new ceres::AutoDiffCostFunction<PhotometricResidual, 1, 3, 1, 2>(new PhotometricResidual{
              &lp->geometry[p], lp->interpolators[target].get(), s.ray, s.value});
      lp->problem->AddResidualBlock(cost, lp->loss.get(), plane_block_, yaw_block_, exposure);
    }
    lp->pair_residuals[p] = static_cast<int>(samples.size());
    lp->num_residuals += static_cast<int>(samples.size());
    ++lp->num_pairs;
  }

  // The "before" cost: the initial plane, same residuals, with the exposure
  // of the coarse solution (so only geometry differs).
  void MeasureInitialCost(LevelProblem* lp, PhotometricResult* result) {
    const double keep[4] = {plane_block_[0], plane_block_[1], plane_block_[2], yaw_block_[0]};
    plane_block_[0] = initial_.plane.height;
    plane_block_[1] = initial_.plane.pitch;
    plane_block_[2] = initial_.plane.roll;
    yaw_block_[0] = initial_.yaw_offset;
    result->initial_cost = RobustCost(lp->problem.get());
    result->initial_rms = RawRms(lp->problem.get());
    plane_block_[0] = keep[0];
    plane_block_[1] = keep[1];
    plane_block_[2] = keep[2];
    yaw_block_[0] = keep[3];
  }

  void Solve(LevelProblem* lp, ceres::Solver::Summary* summary) const {
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_QR;
    solver_options.max_num_iterations = options_.max_iterations;
    solver_options.num_threads = options_.threads;
    solver_options.function_tolerance = 1e-8;
    solver_options.parameter_tolerance = 1e-10;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solve(solver_options, lp->problem.get(), summary);
  }

  // Takes the level's solution as the estimate and reports it.
  void RecordLevel(int l, const Level& level, const LevelProblem& lp,
                   const ceres::Solver::Summary& ceres_summary, PhotometricResult* result) {
    estimate_.plane.height = plane_block_[0];
    estimate_.plane.pitch = plane_block_[1];
    estimate_.plane.roll = plane_block_[2];
    estimate_.yaw_offset = yaw_block_[0];
    LevelSummary summary;
    summary.level = l;
    summary.num_pairs = lp.num_pairs;
    summary.num_residuals = lp.num_residuals;
    summary.initial_cost = ceres_summary.initial_cost;
    summary.final_cost = ceres_summary.final_cost;
    summary.iterations = static_cast<int>(ceres_summary.iterations.size());
    summary.estimate = estimate_;
    result->levels.push_back(summary);
    LogInfo("calibrate: level ", l, " (", level.width, "x", level.height, "): ", lp.num_residuals,
            " pixels in ", lp.num_pairs, " pairs, cost ", ceres_summary.initial_cost, " -> ",
            ceres_summary.final_cost, ", height ", estimate_.plane.height, " m, pitch ",
            estimate_.plane.pitch * 180 / M_PI, " deg, roll ", estimate_.plane.roll * 180 / M_PI,
            " deg, yaw offset ", estimate_.yaw_offset * 180 / M_PI, " deg");
  }

  // An estimate on the search bound: the data cannot determine it, or the
  // initial calibration is too far off.
  std::string BoundFailure(const PhotometricResult& result) const {
    const double values[4] = {estimate_.plane.height, estimate_.plane.pitch, estimate_.plane.roll,
                              estimate_.yaw_offset};
    const char* names[4] = {"height", "pitch", "roll", "yaw offset"};
    for (int i = 0; i < (options_.estimate_yaw ? 4 : 3); ++i) {
      const double tolerance = 1e-6 * (bounds_.upper[i] - bounds_.lower[i]);
      if (values[i] <= bounds_.lower[i] + tolerance || values[i] >= bounds_.upper[i] - tolerance) {
        return Concat("the ", names[i], " estimate ran into the search bound (initial value +- ",
                      i == 0 ? options_.max_height_change : options_.max_angle_change_deg,
                      i == 0 ? " m" : " deg",
                      "): the data cannot determine the plane, or the initial calibration is "
                      "too far off",
                      result.static_rms <= result.final_rms
                          ? Concat(" (", StaticExplanation(result), ")")
                          : std::string());
      }
    }
    return "";
  }

  // Standard deviations of the plane (and yaw) from the finest problem's
  // covariance, scaled by the residual variance; too large is a failure.
  std::string EstimateStddev(PhotometricResult* result) {
    ceres::Covariance::Options covariance_options;
    covariance_options.algorithm_type = ceres::DENSE_SVD;
    covariance_options.num_threads = options_.threads;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks = {{plane_block_, plane_block_}};
    if (options_.estimate_yaw) blocks.emplace_back(yaw_block_, yaw_block_);
    if (!covariance.Compute(blocks, finest_->problem.get())) {
      return "the covariance of the plane parameters is rank-deficient: the data cannot "
             "determine the plane (too little motion or texture)";
    }
    const int num_parameters = 3 + (options_.estimate_yaw ? 1 : 0) +
                               (options_.estimate_exposure ? 2 * finest_->num_pairs : 0);
    const double dof = std::max(1, finest_->num_residuals - num_parameters);
    const double variance = 2.0 * result->final_cost / dof;
    double plane_cov[9];
    covariance.GetCovarianceBlock(plane_block_, plane_block_, plane_cov);
    for (int i = 0; i < 3; ++i)
      result->stddev[i] = std::sqrt(std::max(0.0, plane_cov[4 * i] * variance));
    if (options_.estimate_yaw) {
      double yaw_cov = 0;
      covariance.GetCovarianceBlock(yaw_block_, yaw_block_, &yaw_cov);
      result->stddev[3] = std::sqrt(std::max(0.0, yaw_cov * variance));
    }
    const auto& s = result->stddev;
    const double max_angle = options_.max_angle_stddev_deg * M_PI / 180.0;
    if (!(s[0] <= options_.max_height_stddev) || !(s[1] <= max_angle) || !(s[2] <= max_angle) ||
        !(s[3] <= max_angle)) {
      return Concat("the data cannot determine the plane well enough (std dev height ", s[0],
                    " m, pitch ", s[1] * 180 / M_PI, " deg, roll ", s[2] * 180 / M_PI, " deg, yaw ",
                    s[3] * 180 / M_PI, " deg; limits ", options_.max_height_stddev, " m, ",
                    options_.max_angle_stddev_deg, " deg)");
    }
    return "";
  }

  const std::vector<AlignmentFrame>& frames_;
  const std::vector<FramePair>& pairs_;
  const AlignmentCamera& camera_;
  const PlaneParameters& initial_;
  const PhotometricOptions& options_;
  const SearchBounds bounds_;
  const std::vector<Level> pyramid_;
  PlaneParameters estimate_;
  // Ceres parameter blocks (height, pitch, roll), (yaw offset), per pair
  // (log gain, bias).
  double plane_block_[3];
  double yaw_block_[1];
  std::vector<std::array<double, 2>> exposure_;
  std::unique_ptr<LevelProblem> finest_;
};

}  // namespace

void PhotometricOptions::Validate() const {
  ValidateFields(*this, "calibrate");
  BIPM_CHECK(finest_level < pyramid_levels,
             "calibrate: finest_level must be in [0, pyramid_levels), got ", finest_level);
  BIPM_CHECK(max_forward > min_forward, "calibrate: need 0 <= min_forward < max_forward, got ",
             min_forward, ", ", max_forward);
}

Pose ApplyYawOffset(const Pose& vehicle_from_camera, double yaw_offset) {
  Pose out = vehicle_from_camera;
  out.linear() = RotationZ(yaw_offset) * vehicle_from_camera.linear();
  return out;
}

Eigen::Matrix3d TargetFromReferenceHomography(const AlignmentCamera& camera,
                                              const PlaneParameters& parameters,
                                              const Pose& target_from_reference_vehicle) {
  const Pose vehicle_from_camera =
      ApplyYawOffset(camera.vehicle_from_camera, parameters.yaw_offset);
  const Eigen::Matrix3d R = vehicle_from_camera.linear();
  const Eigen::Vector3d t = vehicle_from_camera.translation();
  const Eigen::Vector3d n = parameters.plane.RoadFromVehicle().linear().row(2).transpose();
  // Plane in the reference camera frame: n_c . p_c = d_c.
  const Eigen::Vector3d n_c = R.transpose() * n;
  const double d_c = parameters.plane.height - n.dot(t);
  const Pose camera_k_from_camera_j =
      vehicle_from_camera.inverse() * target_from_reference_vehicle * vehicle_from_camera;
  const Eigen::Matrix3d H_c = camera_k_from_camera_j.linear() +
                              camera_k_from_camera_j.translation() * n_c.transpose() / d_c;
  const Eigen::Matrix3d R_ic = camera.image_from_camera.linear();
  return camera.K * R_ic * H_c * R_ic.transpose() * camera.K.inverse();
}

PhotometricResult AlignRoadPlane(const std::vector<AlignmentFrame>& frames,
                                 const std::vector<FramePair>& pairs, const AlignmentCamera& camera,
                                 const PlaneParameters& initial,
                                 const PhotometricOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  CheckAlignmentInputs(frames, pairs, camera, initial, options);
  PhotometricResult result;
  result.initial = initial;
  result.final = initial;
  if (pairs.empty()) {
    result.failure = "no frame pairs with enough motion: the data cannot determine the plane";
    return Finished(std::move(result), start);
  }
  PlaneAligner aligner(frames, pairs, camera, initial, options);
  result.failure = aligner.Run(&result);
  result.success = result.failure.empty();
  return Finished(std::move(result), start);
}

}  // namespace bipm
