#include "bev/view_refine.h"

#include <ceres/ceres.h>
#include <ceres/cubic_interpolation.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <opencv2/imgproc.hpp>

#include "bev/photometric_core.h"
#include "bev/sampler.h"
#include "core/error.h"

namespace bipm {
namespace {

constexpr double kDeg = M_PI / 180.0;
// A cell counts (and is interpolated) where the view sees it with at least
// this many raw pixels per coarse cell: below, it is mostly blur.
constexpr float kMinWeight = 0.3f;
// The running label only where it was seen sharp (raw pixels per coarse
// cell): seen from far away, a cell's image-space footprint covers more road
// on its far side than its near side, so distant samples read it a little
// too far out, a bias the alignment would carry into the nearer view.
constexpr float kMinLabelWeight = 0.8f;
// Texture: per kBlock x kBlock block (1 = every cell) the strongest gradient, above
// kMinGradient grey levels per cell and kMinSnr times the BEV image noise.
constexpr int kBlock = 1;
constexpr float kMinGradient = 0.01f;
constexpr float kMinSnr = 3.0f;
constexpr size_t kMaxCells = 4000;
// Texture shared by the views: after alignment the residual rms must be
// well below the spread of the label's values at the cells used. Sensor
// noise passes the gradient tests in places (in the BEV it is correlated,
// so its estimate is low) but does not repeat from view to view.
constexpr double kMaxResidualShare = 0.6;
constexpr int kIterations = 30;

using Interpolator = ceres::BiCubicInterpolator<ceres::Grid2D<float, 1>>;

// A view (or the running label) on one level of the coarse grid.
struct Layer {
  cv::Mat grey;    // CV_32FC1, [0, 1]
  cv::Mat weight;  // CV_32FC1, min(density, 1), 0 where unseen
  cv::Mat usable;  // CV_8UC1: weight >= kMinWeight, eroded for the bicubic support
};

Layer MakeLayer(const cv::Mat& grey, const cv::Mat& weight, float min_weight) {
  Layer layer{grey, weight, cv::Mat()};
  cv::Mat usable = weight >= min_weight;
  cv::erode(usable, layer.usable, cv::Mat::ones(5, 5, CV_8UC1));
  return layer;
}

// Levels by normalised pyrDown, so unseen cells do not darken their neighbours.
std::vector<Layer> MakePyramid(const cv::Mat& grey, const cv::Mat& weight, int levels,
                               float min_weight) {
  std::vector<Layer> pyramid{MakeLayer(grey, weight, min_weight)};
  cv::Mat g = grey, w = weight;
  for (int l = 1; l < levels; ++l) {
    cv::Mat gw, down_gw, down_w;
    cv::pyrDown(g.mul(w), down_gw);
    cv::pyrDown(w, down_w);
    cv::Mat safe = cv::max(down_w, 1e-6f);
    g = down_gw / safe;
    w = down_w;
    pyramid.push_back(MakeLayer(g, w, min_weight));
  }
  return pyramid;
}

// View j sampled on the coarse grid at pose T (grey and weight).
void SampleView(const BevMapper& coarse, const RawPyramid& raw, const Pose& pose, cv::Mat* grey,
                cv::Mat* weight) {
  BevSamplingMap map;
  coarse.MapPair(pose, &map);
  cv::Mat bev;
  SampleOptions options;
  options.output_depth = CV_32F;
  SampleBev(raw, map, &bev, options);
  cv::cvtColor(bev, *grey, cv::COLOR_BGR2GRAY);
  *grey *= 1.0 / 255.0;
  cv::min(map.density, 1.0f, *weight);
  weight->setTo(0.0f, map.valid == 0);
}

// Road point (x, y) of level-0 cell index (row, col) and back.
struct CellFrame {
  double x_max, y_min, resolution;
  Eigen::Vector2d Road(double row, double col) const {
    return {x_max - (row + 0.5) * resolution, y_min + (col + 0.5) * resolution};
  }
};

inline double Value(double v) { return v; }
template <typename J>
double Value(const J& j) {
  return j.a;
}

// r = exp(a) * V(D p) + b - L(p), D = yaw about the centre c, then shift.
struct AlignResidual {
  const Interpolator* view;
  const cv::Mat* usable;  // of the view, this level
  CellFrame frame;
  double scale;            // level-0 index -> this level's index
  Eigen::Vector2d offset;  // p - c
  Eigen::Vector2d centre;  // c
  double reference;

  template <typename T>
  bool operator()(const T* motion, const T* exposure, T* residual) const {
    using std::cos;
    using std::exp;
    using std::sin;
    const T c = cos(motion[0]), s = sin(motion[0]);
    const T x = c * offset.x() - s * offset.y() + centre.x() + motion[1];
    const T y = s * offset.x() + c * offset.y() + centre.y() + motion[2];
    const T row = ((frame.x_max - x) / frame.resolution - 0.5) * scale;
    const T col = ((y - frame.y_min) / frame.resolution - 0.5) * scale;
    const int r = static_cast<int>(std::lround(Value(row)));
    const int k = static_cast<int>(std::lround(Value(col)));
    if (r < 0 || k < 0 || r >= usable->rows || k >= usable->cols || !usable->at<uint8_t>(r, k)) {
      residual[0] = T(0);  // left the view: drops out
      return true;
    }
    T value;
    view->Evaluate(row, col, &value);
    residual[0] = exp(exposure[0]) * value + exposure[1] - T(reference);
    return true;
  }
};

struct Cell {
  int row, col;  // this level
  float gradient;
};

// The textured cells of the label seen by the view, strongest per block.
std::vector<Cell> SelectCells(const Layer& label, const Layer& view) {
  const cv::Mat gradient = GradientMagnitude(label.grey);
  const NoiseLevels noise = EstimateNoiseLevels(label.grey, label.usable);
  std::vector<Cell> cells;
  for (int r0 = 0; r0 < label.grey.rows; r0 += kBlock) {
    for (int c0 = 0; c0 < label.grey.cols; c0 += kBlock) {
      Cell best{-1, -1, kMinGradient};
      for (int r = r0; r < std::min(r0 + kBlock, label.grey.rows); ++r) {
        for (int c = c0; c < std::min(c0 + kBlock, label.grey.cols); ++c) {
          const float g = gradient.at<float>(r, c);
          if (!(g > best.gradient) || !label.usable.at<uint8_t>(r, c) ||
              !view.usable.at<uint8_t>(r, c) ||
              g < kMinSnr * noise[NoiseBin(label.grey.at<float>(r, c))]) {
            continue;
          }
          best = {r, c, g};
        }
      }
      if (best.row >= 0) cells.push_back(best);
    }
  }
  if (cells.size() > kMaxCells) {
    std::stable_sort(cells.begin(), cells.end(),
                     [](const Cell& a, const Cell& b) { return a.gradient > b.gradient; });
    cells.resize(kMaxCells);
  }
  return cells;
}

// Centroid (road frame) of the cells both see, level 0.
Eigen::Vector2d OverlapCentre(const Layer& label, const Layer& view, const CellFrame& frame) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double n = 0;
  for (int r = 0; r < label.grey.rows; ++r) {
    for (int c = 0; c < label.grey.cols; ++c) {
      if (!label.usable.at<uint8_t>(r, c) || !view.usable.at<uint8_t>(r, c)) continue;
      sum += frame.Road(r, c);
      n += 1;
    }
  }
  return n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d::Zero();
}

// The running label on the coarse grid: the views fused so far (each moved
// by its correction), their mean weighted by min(density, 1).
class RunningLabel {
 public:
  RunningLabel(int rows, int cols)
      : sum_(rows, cols, CV_32FC1, cv::Scalar(0)), weight_(rows, cols, CV_32FC1, cv::Scalar(0)) {}
  void Add(const cv::Mat& grey, const cv::Mat& weight) {
    sum_ += grey.mul(weight);
    weight_ += weight;
  }
  cv::Mat grey() const { return sum_ / cv::max(weight_, 1e-6f); }
  cv::Mat weight() const { return cv::min(weight_, 1.0f); }

 private:
  cv::Mat sum_, weight_;
};

// The motion in full form p -> R p + t_full from the centred one.
struct Motion {
  double yaw = 0, tx = 0, ty = 0;  // about the origin of road frame i
};

Motion FromCentred(const double m[3], const Eigen::Vector2d& c) {
  const Eigen::Rotation2Dd R(m[0]);
  const Eigen::Vector2d t = c - (R * c) + Eigen::Vector2d(m[1], m[2]);
  return {m[0], t.x(), t.y()};
}

void ToCentred(const Motion& motion, const Eigen::Vector2d& c, double m[3]) {
  const Eigen::Rotation2Dd R(motion.yaw);
  const Eigen::Vector2d t = Eigen::Vector2d(motion.tx, motion.ty) - c + R * c;
  m[0] = motion.yaw;
  m[1] = t.x();
  m[2] = t.y();
}

// Resamples a level-0 image of view j (at its VO pose) as corrected by motion.
cv::Mat WarpToLabel(const cv::Mat& image, const Motion& motion, const CellFrame& frame,
                    int interpolation) {
  // index (col, row) -> road -> D -> road -> index (col', row').
  const double res = frame.resolution;
  Eigen::Matrix3d road_from_index;
  road_from_index << 0, -res, frame.x_max - 0.5 * res,  //
      res, 0, frame.y_min + 0.5 * res,                  //
      0, 0, 1;
  Eigen::Matrix3d d;
  const double c = std::cos(motion.yaw), s = std::sin(motion.yaw);
  d << c, -s, motion.tx, s, c, motion.ty, 0, 0, 1;
  const Eigen::Matrix3d m = road_from_index.inverse() * d * road_from_index;
  cv::Mat affine = (cv::Mat_<double>(2, 3) << m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2));
  cv::Mat out;
  cv::warpAffine(image, out, affine, image.size(), interpolation | cv::WARP_INVERSE_MAP,
                 cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

struct Solve {
  ViewCorrection correction;
  Motion motion;
  double exposure[2] = {0, 0};
};

// One view against the running label, coarse to fine.
Solve AlignView(const std::vector<Layer>& label, const std::vector<Layer>& view,
                const CellFrame& frame, const Motion& prediction, ViewCorrection bounds,
                const PoseRefineOptions& options) {
  Solve out;
  out.correction = bounds;
  ViewCorrection& vc = out.correction;
  const Eigen::Vector2d centre = OverlapCentre(label[0], view[0], frame);
  double motion[3];
  ToCentred(prediction, centre, motion);
  const double hi[3] = {vc.max_yaw, vc.max_shift, vc.max_shift};
  for (int i = 0; i < 3; ++i) motion[i] = std::clamp(motion[i], -0.9 * hi[i], 0.9 * hi[i]);
  double* exposure = out.exposure;
  const auto loss = MakeRobustLoss("huber", options.loss_scale);
  for (int l = options.levels - 1; l >= 0; --l) {
    const std::vector<Cell> cells = SelectCells(label[l], view[l]);
    const int needed = std::max(20, options.min_cells >> (2 * l));
    if (static_cast<int>(cells.size()) < needed) {
      if (l > 0) continue;  // a coarse level may lack texture; the finest decides
      vc.cells = static_cast<int>(cells.size());
      vc.fallback = "textureless";
      return out;
    }
    ceres::Grid2D<float, 1> grid(view[l].grey.ptr<float>(), 0, view[l].grey.rows, 0,
                                 view[l].grey.cols);
    Interpolator interpolator(grid);
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    const double scale = std::ldexp(1.0, -l);
    for (const Cell& cell : cells) {
      const Eigen::Vector2d p = frame.Road(cell.row / scale, cell.col / scale);
      auto* cost = new ceres::AutoDiffCostFunction<AlignResidual, 1, 3, 2>(
          new AlignResidual{&interpolator, &view[l].usable, frame, scale, p - centre, centre,
                            label[l].grey.at<float>(cell.row, cell.col)});
      problem.AddResidualBlock(cost, loss.get(), motion, exposure);
    }
    for (int i = 0; i < 3; ++i) {
      problem.SetParameterLowerBound(motion, i, -hi[i]);
      problem.SetParameterUpperBound(motion, i, hi[i]);
    }
    problem.SetParameterLowerBound(exposure, 0, -1.0);
    problem.SetParameterUpperBound(exposure, 0, 1.0);
    problem.SetParameterLowerBound(exposure, 1, -0.5);
    problem.SetParameterUpperBound(exposure, 1, 0.5);
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_QR;
    solver_options.max_num_iterations = kIterations;
    solver_options.num_threads = 1;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    if (!summary.IsSolutionUsable()) {
      vc.fallback = "solver failed";
      return out;
    }
    if (l > 0) continue;
    const int n = static_cast<int>(cells.size());
    vc.cells = n;
    vc.final_cost = summary.final_cost / n;
    // The cost at the VO pose with the fitted exposure: only geometry differs.
    const double keep[3] = {motion[0], motion[1], motion[2]};
    std::fill(motion, motion + 3, 0.0);
    vc.initial_cost = RobustCost(&problem) / n;
    std::copy(keep, keep + 3, motion);
    for (int i = 0; i < 3; ++i) {
      if (std::abs(motion[i]) >= hi[i] * (1 - 1e-3)) {
        vc.fallback = "on the bound";
        return out;
      }
    }
    double sum = 0, sum2 = 0;
    for (const Cell& cell : cells) {
      const double v = label[0].grey.at<float>(cell.row, cell.col);
      sum += v;
      sum2 += v * v;
    }
    const double spread = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
    if (!(RawRms(&problem) <= kMaxResidualShare * spread)) {
      vc.fallback = "textureless";
      return out;
    }
    if (!(vc.final_cost <= vc.initial_cost)) {
      vc.fallback = "cost did not drop";
      return out;
    }
    ceres::Covariance::Options covariance_options;
    covariance_options.algorithm_type = ceres::DENSE_SVD;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks = {{motion, motion}};
    double cov[9];
    if (!covariance.Compute(blocks, &problem) ||
        !covariance.GetCovarianceBlock(motion, motion, cov)) {
      vc.fallback = "ill-determined";
      return out;
    }
    const double variance = 2.0 * summary.final_cost / std::max(1, n - 5);
    const double sd_yaw = std::sqrt(std::max(0.0, cov[0] * variance));
    const double sd_shift = std::sqrt(std::max(0.0, std::max(cov[4], cov[8]) * variance));
    if (!(sd_yaw <= options.max_yaw_stddev_deg * kDeg) || !(sd_shift <= options.max_shift_stddev)) {
      vc.fallback = "ill-determined";
      return out;
    }
  }
  vc.refined = true;
  vc.yaw = motion[0];
  vc.shift = std::hypot(motion[1], motion[2]);
  out.motion = FromCentred(motion, centre);
  return out;
}

}  // namespace

void PoseRefineOptions::Validate() const { ValidateFields(*this, "pose refinement"); }

BevGrid RefineGrid(const BevGrid& label_grid, const PoseRefineOptions& options) {
  BevGrid grid = label_grid;
  grid.resolution = label_grid.resolution * options.cell_factor;
  return grid;
}

Pose ApplyRoadCorrection(const Pose& vehicle_j_from_vehicle_i, const RoadPlane& plane, double yaw,
                         double tx, double ty) {
  Pose d = Pose::Identity();
  d.linear() = RotationZ(yaw);
  d.translation() = Eigen::Vector3d(tx, ty, 0.0);
  return vehicle_j_from_vehicle_i * plane.VehicleFromRoad() * d * plane.RoadFromVehicle();
}

PoseRefineStats RefineViewPoses(const BevMapper& coarse, std::vector<LabelCandidate>* candidates,
                                const PoseRefineOptions& options) {
  options.Validate();
  PoseRefineStats stats;
  if (candidates->empty() || (*candidates)[0].pyramid == nullptr) return stats;
  const BevGrid& grid = coarse.grid();
  const CellFrame frame{grid.x_max, grid.y_min, grid.resolution};
  RunningLabel running(grid.rows(), grid.cols());
  {
    cv::Mat grey, weight;
    SampleView(coarse, *(*candidates)[0].pyramid, (*candidates)[0].vehicle_j_from_vehicle_i, &grey,
               &weight);
    running.Add(grey, weight);
  }
  // VO errors grow smoothly along the window: the last correction predicts the next.
  Motion prediction;
  for (size_t k = 1; k < candidates->size(); ++k) {
    LabelCandidate& candidate = (*candidates)[k];
    if (candidate.pyramid == nullptr) continue;
    const double travelled = candidate.vehicle_j_from_vehicle_i.translation().norm();
    ViewCorrection bounds;
    bounds.frame_offset = candidate.frame_offset;
    bounds.max_shift = options.max_shift_floor + options.max_shift_share * travelled;
    bounds.max_yaw = (options.max_yaw_floor_deg + options.max_yaw_per_m_deg * travelled) * kDeg;
    cv::Mat grey, weight;
    SampleView(coarse, *candidate.pyramid, candidate.vehicle_j_from_vehicle_i, &grey, &weight);
    const Solve solve = AlignView(
        MakePyramid(running.grey(), running.weight(), options.levels, kMinLabelWeight),
        MakePyramid(grey, weight, options.levels, kMinWeight), frame, prediction, bounds, options);
    stats.views.push_back(solve.correction);
    if (!solve.correction.refined) {
      ++stats.fallbacks;
      continue;  // keeps its VO pose, and stays out of the anchor
    }
    const Motion& m = solve.motion;
    candidate.vehicle_j_from_vehicle_i =
        ApplyRoadCorrection(candidate.vehicle_j_from_vehicle_i, coarse.plane(), m.yaw, m.tx, m.ty);
    cv::Mat moved = WarpToLabel(grey, m, frame, cv::INTER_LINEAR) * std::exp(solve.exposure[0]) +
                    solve.exposure[1];
    running.Add(moved, WarpToLabel(weight, m, frame, cv::INTER_LINEAR));
    prediction = m;
    ++stats.refined;
    stats.mean_shift += solve.correction.shift;
    stats.max_shift = std::max(stats.max_shift, solve.correction.shift);
    stats.max_yaw = std::max(stats.max_yaw, std::abs(solve.correction.yaw));
    stats.mean_final_cost += solve.correction.final_cost;
  }
  if (stats.refined > 0) {
    stats.mean_shift /= stats.refined;
    stats.mean_final_cost /= stats.refined;
  }
  return stats;
}

}  // namespace bipm
