#include "bev/view_refine.h"

#include <ceres/ceres.h>
#include <ceres/cubic_interpolation.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <utility>
#include <opencv2/imgproc.hpp>

#include "bev/correction_filter.h"
#include "bev/photometric_core.h"
#include "bev/sampler.h"
#include "core/error.h"

namespace bipm {
namespace {

constexpr double kDeg = M_PI / 180.0;
// A cell counts (and is interpolated) where the view sees it with at least
// this many raw pixels per coarse cell: below, it is mostly blur.
constexpr float kMinWeight = 0.3f;
// The running label only where some view saw it with this many raw pixels
// per coarse cell (a density, not the footprint's shape: with
// match_footprints the views are compared at the label's footprint instead).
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

// blur: the Gaussian (cells) both images are compared through.
Layer MakeLayer(const cv::Mat& grey, const cv::Mat& weight, float min_weight, double blur) {
  Layer layer{grey, weight, cv::Mat()};
  if (blur > 0) cv::GaussianBlur(grey, layer.grey, cv::Size(0, 0), blur);
  cv::Mat usable = weight >= min_weight;
  cv::erode(usable, layer.usable, cv::Mat::ones(5, 5, CV_8UC1));
  return layer;
}

// Levels by normalised pyrDown, so unseen cells do not darken their neighbours.
std::vector<Layer> MakePyramid(const cv::Mat& grey, const cv::Mat& weight, int levels,
                               float min_weight, double blur) {
  std::vector<Layer> pyramid{MakeLayer(grey, weight, min_weight, blur)};
  cv::Mat g = grey, w = weight;
  for (int l = 1; l < levels; ++l) {
    cv::Mat gw, down_gw, down_w;
    cv::pyrDown(g.mul(w), down_gw);
    cv::pyrDown(w, down_w);
    cv::Mat safe = cv::max(down_w, 1e-6f);
    g = down_gw / safe;
    w = down_w;
    pyramid.push_back(MakeLayer(g, w, min_weight, blur));
  }
  return pyramid;
}

// View j sampled on the coarse grid at pose T (grey and weight); grey null:
// the map and the weight alone (SampleMatched reads the grey instead).
void SampleView(const BevMapper& coarse, const RawPyramid& raw, const Pose& pose, cv::Mat* grey,
                cv::Mat* weight, BevSamplingMap* out_map = nullptr) {
  BevSamplingMap local;
  BevSamplingMap& map = out_map ? *out_map : local;
  coarse.MapPair(pose, &map);
  if (grey != nullptr) {
    cv::Mat bev;
    SampleOptions options;
    options.output_depth = CV_32F;
    SampleBev(raw, map, &bev, options);
    cv::cvtColor(bev, *grey, cv::COLOR_BGR2GRAY);
    *grey *= 1.0 / 255.0;
  }
  cv::min(map.density, 1.0f, *weight);
  weight->setTo(0.0f, map.valid == 0);
}

// Per cell the Jacobian of the coarse BEV -> raw map (raw pixels per coarse
// cell), columns a = d raw / d col, b = d raw / d row, by differences between
// neighbouring cells as BevMapper::FinishCell takes them; 0 where unseen.
cv::Mat MapJacobian(const BevSamplingMap& map) {
  cv::Mat jacobian(map.rows, map.cols, CV_32FC4, cv::Scalar::all(0));
  auto seen = [&](int r, int c) {
    return r >= 0 && c >= 0 && r < map.rows && c < map.cols && map.valid.at<uint8_t>(r, c);
  };
  auto at = [&](int r, int c) {
    return Eigen::Vector2d(map.raw_x.at<float>(r, c), map.raw_y.at<float>(r, c));
  };
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.cols; ++c) {
      if (!seen(r, c)) continue;
      Eigen::Vector2d a(1, 0), b(0, 1);
      const bool left = seen(r, c - 1), right = seen(r, c + 1);
      const bool up = seen(r - 1, c), down = seen(r + 1, c);
      if ((left || right) && (up || down)) {
        a = left && right ? Eigen::Vector2d(0.5 * (at(r, c + 1) - at(r, c - 1)))
            : right       ? Eigen::Vector2d(at(r, c + 1) - at(r, c))
                          : Eigen::Vector2d(at(r, c) - at(r, c - 1));
        b = up && down ? Eigen::Vector2d(0.5 * (at(r + 1, c) - at(r - 1, c)))
            : down     ? Eigen::Vector2d(at(r + 1, c) - at(r, c))
                       : Eigen::Vector2d(at(r, c) - at(r - 1, c));
      }
      jacobian.at<cv::Vec4f>(r, c) = cv::Vec4f(a.x(), a.y(), b.x(), b.y());
    }
  }
  return jacobian;
}

// The road a view's sample of a cell stands for, in cell units: the cell
// itself where a raw pixel is smaller than it, a raw pixel (the bilinear
// read at mip level 0) where larger. Per singular direction v_k of J (cell
// space) the kernel extends max(1, 1 / s_k) cells: K = sum_k max(1, 1 / s_k)
// v_k v_k^T, symmetric, stored (k00, k01, k11).
cv::Vec3f KernelOf(const cv::Vec4f& j) {
  // M = J^T J = [a b; b c], its eigenvalues s_k^2 in closed form; with unit
  // eigenvectors v1 (major) and v2, K = f2 I + (f1 - f2) v1 v1^T.
  const double a = j[0] * j[0] + j[1] * j[1], c = j[2] * j[2] + j[3] * j[3];
  const double b = j[0] * j[2] + j[1] * j[3];
  const double half_trace = 0.5 * (a + c);
  const double root = std::sqrt(std::max(0.0, 0.25 * (a - c) * (a - c) + b * b));
  const auto f = [](double eigenvalue) {
    return std::max(1.0, 1.0 / std::sqrt(std::max(eigenvalue, 1e-12)));
  };
  // The minor one as det(J)^2 / l1: no cancellation when J is near singular.
  const double l1 = half_trace + root, det = j[0] * j[3] - j[1] * j[2];
  const double f1 = f(l1), f2 = f(l1 > 0 ? det * det / l1 : 0.0);
  double ex = 1.0, ey = 0.0;  // v1
  if (root > 1e-12 * (a + c)) {
    // (b, l1 - a) or (l1 - c, b), whichever is the longer (both are v1).
    const double px = b, py = l1 - a, qx = l1 - c, qy = b;
    const bool first = px * px + py * py >= qx * qx + qy * qy;
    ex = first ? px : qx;
    ey = first ? py : qy;
    const double norm = std::sqrt(ex * ex + ey * ey);
    ex /= norm;
    ey /= norm;
  }
  const double d = f1 - f2;
  return cv::Vec3f(static_cast<float>(f2 + d * ex * ex), static_cast<float>(d * ex * ey),
                   static_cast<float>(f2 + d * ey * ey));
}

// The kernels of a view's cells (KernelOf), 0 where unseen.
cv::Mat MapKernels(const BevSamplingMap& map) {
  const cv::Mat jacobian = MapJacobian(map);
  cv::Mat kernel(map.rows, map.cols, CV_32FC3, cv::Scalar::all(0));
  for (int r = 0; r < map.rows; ++r)
    for (int c = 0; c < map.cols; ++c)
      if (map.valid.at<uint8_t>(r, c))
        kernel.at<cv::Vec3f>(r, c) = KernelOf(jacobian.at<cv::Vec4f>(r, c));
  return kernel;
}

// View j's grey at its map's cells, each read over the road the running
// label's sample of that cell stands for (kernel, CV_32FC3; 0 = the map's own
// footprint): its footprint is J_j K, so where view j sees a cell sharper
// than the label (from closer) it is filtered to the label's footprint.
// Where view j is the blurrier one, J_j K is below a pixel and the sampler
// reads it as it would anyway.
void SampleMatched(const BevMapper& coarse, const RawPyramid& raw, const BevSamplingMap& map,
                   const cv::Mat& kernel, cv::Mat* grey) {
  const cv::Mat jacobian = MapJacobian(map);
  grey->create(map.rows, map.cols, CV_32FC1);
  grey->setTo(0.0f);
  const PyramidSampler sampler(raw);
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.cols; ++c) {
      if (!map.valid.at<uint8_t>(r, c)) continue;
      const cv::Vec4f& j = jacobian.at<cv::Vec4f>(r, c);
      const cv::Vec3f& k = kernel.at<cv::Vec3f>(r, c);
      cv::Vec4f footprint = map.footprint.at<cv::Vec4f>(r, c);
      // K = I (the label's views saw the cell sharper than a cell): J K is
      // the map's own Jacobian, and its footprint the map's.
      const bool identity =
          std::abs(k[0] - 1.0f) < 1e-4f && std::abs(k[1]) < 1e-4f && std::abs(k[2] - 1.0f) < 1e-4f;
      if (k[0] > 0 && !identity) {
        Eigen::Matrix2d jj, kk;
        jj << j[0], j[2], j[1], j[3];
        kk << k[0], k[1], k[1], k[2];
        const Eigen::Matrix2d m = jj * kk;
        footprint = CellFootprint(m(0, 0), m(1, 0), m(0, 1), m(1, 1), coarse.options());
      }
      float acc[3] = {0, 0, 0};
      sampler.Sample(map.raw_x.at<float>(r, c), map.raw_y.at<float>(r, c), footprint, acc);
      // The weights of cv::COLOR_BGR2GRAY, as SampleView converts.
      grey->at<float>(r, c) = (0.114f * acc[0] + 0.587f * acc[1] + 0.299f * acc[2]) / 255.f;
    }
  }
}

constexpr const char* kOnTheBound = "on the bound";

// Road point (x, y) of level-0 cell index (row, col) and back.
struct CellFrame {
  double x_max, y_min, resolution;
  Eigen::Vector2d Road(double row, double col) const {
    return {x_max - (row + 0.5) * resolution, y_min + (col + 0.5) * resolution};
  }
};

// r = exp(a) * V(D p) + b - L(p), D = yaw about the centre c, then shift;
// its Jacobian in closed form from the interpolator's gradient.
class AlignResidual : public ceres::SizedCostFunction<1, 3, 2> {
 public:
  AlignResidual(const Interpolator* view, const cv::Mat* usable, const CellFrame& frame,
                double scale, const Eigen::Vector2d& offset, const Eigen::Vector2d& centre,
                double reference)
      : view_(view),
        usable_(usable),
        frame_(frame),
        scale_(scale),
        offset_(offset),
        centre_(centre),
        reference_(reference) {}

  bool Evaluate(double const* const* parameters, double* residual,
                double** jacobians) const override {
    const double* motion = parameters[0];
    const double* exposure = parameters[1];
    const double c = std::cos(motion[0]), s = std::sin(motion[0]);
    const double x = c * offset_.x() - s * offset_.y() + centre_.x() + motion[1];
    const double y = s * offset_.x() + c * offset_.y() + centre_.y() + motion[2];
    const double k = scale_ / frame_.resolution;  // index per metre
    const double row = ((frame_.x_max - x) / frame_.resolution - 0.5) * scale_;
    const double col = ((y - frame_.y_min) / frame_.resolution - 0.5) * scale_;
    const int r = static_cast<int>(std::lround(row));
    const int q = static_cast<int>(std::lround(col));
    double value = 0, d_row = 0, d_col = 0;
    const bool inside =
        r >= 0 && q >= 0 && r < usable_->rows && q < usable_->cols && usable_->at<uint8_t>(r, q);
    if (inside) view_->Evaluate(row, col, &value, &d_row, &d_col);
    const double gain = std::exp(exposure[0]);
    // Left the view: drops out.
    residual[0] = inside ? gain * value + exposure[1] - reference_ : 0.0;
    if (jacobians == nullptr) return true;
    // d row / dx = -k, d col / dy = k; dx / dyaw = -(y - cy - ty), dy / dyaw = x - cx - tx.
    const double dv_dx = -k * d_row, dv_dy = k * d_col;
    if (jacobians[0] != nullptr) {
      const double dx_dyaw = -s * offset_.x() - c * offset_.y();
      const double dy_dyaw = c * offset_.x() - s * offset_.y();
      jacobians[0][0] = inside ? gain * (dv_dx * dx_dyaw + dv_dy * dy_dyaw) : 0.0;
      jacobians[0][1] = inside ? gain * dv_dx : 0.0;
      jacobians[0][2] = inside ? gain * dv_dy : 0.0;
    }
    if (jacobians[1] != nullptr) {
      jacobians[1][0] = inside ? gain * value : 0.0;
      jacobians[1][1] = inside ? 1.0 : 0.0;
    }
    return true;
  }

 private:
  const Interpolator* view_;
  const cv::Mat* usable_;  // of the view, this level
  CellFrame frame_;
  double scale_;            // level-0 index -> this level's index
  Eigen::Vector2d offset_;  // p - c
  Eigen::Vector2d centre_;  // c
  double reference_;
};

struct Cell {
  int row, col;  // this level
  float gradient;
};

// The n cells of the largest gradient, strongest first, ties in their
// order: the first n of a stable sort, without sorting all of them.
std::vector<Cell> Strongest(const std::vector<Cell>& cells, size_t n) {
  std::vector<float> gradients(cells.size());
  for (size_t i = 0; i < cells.size(); ++i) gradients[i] = cells[i].gradient;
  std::nth_element(gradients.begin(), gradients.begin() + (n - 1), gradients.end(),
                   std::greater<float>());
  const float nth = gradients[n - 1];
  size_t ties =
      n - static_cast<size_t>(std::count_if(cells.begin(), cells.end(),
                                            [&](const Cell& c) { return c.gradient > nth; }));
  std::vector<Cell> out;
  out.reserve(n);
  for (const Cell& c : cells) {
    if (c.gradient > nth) {
      out.push_back(c);
    } else if (c.gradient == nth && ties > 0) {
      out.push_back(c);
      --ties;
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Cell& a, const Cell& b) { return a.gradient > b.gradient; });
  return out;
}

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
  return cells.size() > kMaxCells ? Strongest(cells, kMaxCells) : cells;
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
// by its correction), their mean weighted by min(density, 1); with kernels,
// the mean of the views' kernels (KernelOf) likewise: the road the label's
// value of a cell stands for.
class RunningLabel {
 public:
  RunningLabel(int rows, int cols)
      : sum_(rows, cols, CV_32FC1, cv::Scalar(0)), weight_(rows, cols, CV_32FC1, cv::Scalar(0)) {}
  void Add(const cv::Mat& grey, const cv::Mat& weight, const cv::Mat& kernel = cv::Mat()) {
    sum_ += grey.mul(weight);
    weight_ += weight;
    if (kernel.empty()) return;
    cv::Mat w3, weighted;
    cv::merge(std::vector<cv::Mat>{weight, weight, weight}, w3);
    cv::multiply(kernel, w3, weighted);
    if (kernel_sum_.empty()) kernel_sum_ = cv::Mat::zeros(kernel.size(), CV_32FC3);
    kernel_sum_ += weighted;
  }
  cv::Mat grey() const { return sum_ / cv::max(weight_, 1e-6f); }
  cv::Mat weight() const { return cv::min(weight_, 1.0f); }
  cv::Mat kernel() const {
    cv::Mat w3, k;
    const cv::Mat w = cv::max(weight_, 1e-6f);
    cv::merge(std::vector<cv::Mat>{w, w, w}, w3);
    cv::divide(kernel_sum_, w3, k);
    return k;
  }

 private:
  cv::Mat sum_, weight_, kernel_sum_;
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
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();      // of the cells used (road frame i)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // of the centred motion
  // Without match_footprints: view j at its VO pose (grey, weight), which
  // the running label takes moved by the correction.
  cv::Mat vo_grey, vo_weight;
};

void BoundAlignment(ceres::Problem* problem, double* motion, double* exposure, const double hi[3]) {
  for (int i = 0; i < 3; ++i) {
    problem->SetParameterLowerBound(motion, i, -hi[i]);
    problem->SetParameterUpperBound(motion, i, hi[i]);
  }
  problem->SetParameterLowerBound(exposure, 0, -1.0);
  problem->SetParameterUpperBound(exposure, 0, 1.0);
  problem->SetParameterLowerBound(exposure, 1, -0.5);
  problem->SetParameterUpperBound(exposure, 1, 0.5);
}

bool MotionAtBound(const double motion[3], const double hi[3]) {
  for (int i = 0; i < 3; ++i) {
    if (std::abs(motion[i]) >= hi[i] * (1 - 1e-3)) return true;
  }
  return false;
}

// Stops a solve whose motion has sat on its bound for `patience` successful
// iterations: converging along the bound takes the iteration cap, and the
// view is judged on the bound all the same.
class BoundPatience : public ceres::IterationCallback {
 public:
  BoundPatience(const double* motion, const double* hi, int patience)
      : motion_(motion), hi_(hi), patience_(patience) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (!summary.step_is_successful) return ceres::SOLVER_CONTINUE;
    pinned_ = MotionAtBound(motion_, hi_) ? pinned_ + 1 : 0;
    return pinned_ >= patience_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  const double* motion_;
  const double* hi_;
  int patience_, pinned_ = 0;
};

ceres::Solver::Summary SolveQuietly(ceres::Problem* problem, const double* motion, const double* hi,
                                    int bound_patience) {
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = kIterations;
  // No projected line search after each step (Ceres' default with bounds):
  // the step is projected onto the bounds all the same, and the search
  // evaluated the residuals and their Jacobians a second time per iteration.
  solver_options.max_num_line_search_step_size_iterations = 0;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  BoundPatience patience(motion, hi, bound_patience);
  if (bound_patience > 0) {
    solver_options.update_state_every_iteration = true;  // the callback reads the motion
    solver_options.callbacks.push_back(&patience);
  }
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, problem, &summary);
  return summary;
}

// Standard deviation of the label's grey over the cells.
double GreySpread(const Layer& label, const std::vector<Cell>& cells) {
  const int n = static_cast<int>(cells.size());
  double sum = 0, sum2 = 0;
  for (const Cell& cell : cells) {
    const double v = label.grey.at<float>(cell.row, cell.col);
    sum += v;
    sum2 += v * v;
  }
  return std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
}

// Whether the fitted motion's standard deviations are within the options';
// its covariance (yaw, shift about the centre) into *out.
bool WellDetermined(ceres::Problem* problem, double* motion, double final_cost, int n,
                    const PoseRefineOptions& options, Eigen::Matrix3d* out) {
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance covariance(covariance_options);
  std::vector<std::pair<const double*, const double*>> blocks = {{motion, motion}};
  double cov[9];
  if (!covariance.Compute(blocks, problem) || !covariance.GetCovarianceBlock(motion, motion, cov)) {
    return false;
  }
  const double variance = 2.0 * final_cost / std::max(1, n - 5);
  *out = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(cov) * variance;
  const double sd_yaw = std::sqrt(std::max(0.0, cov[0] * variance));
  const double sd_shift = std::sqrt(std::max(0.0, std::max(cov[4], cov[8]) * variance));
  return sd_yaw <= options.max_yaw_stddev_deg * kDeg && sd_shift <= options.max_shift_stddev;
}

// The finest level's verdict on its solved alignment: records the costs and
// returns nullptr when the motion is plausible, else why the view keeps VO.
const char* JudgeFinest(ceres::Problem* problem, const ceres::Solver::Summary& summary,
                        const std::vector<Cell>& cells, const Layer& label, double* motion,
                        const double hi[3], const PoseRefineOptions& options, ViewCorrection* vc,
                        Eigen::Matrix3d* covariance) {
  const int n = static_cast<int>(cells.size());
  vc->cells = n;
  vc->final_cost = summary.final_cost / n;
  // The cost at the VO pose with the fitted exposure: only geometry differs.
  const double keep[3] = {motion[0], motion[1], motion[2]};
  std::fill(motion, motion + 3, 0.0);
  vc->initial_cost = RobustCost(problem) / n;
  std::copy(keep, keep + 3, motion);
  if (MotionAtBound(motion, hi)) return kOnTheBound;
  if (!(RawRms(problem) <= kMaxResidualShare * GreySpread(label, cells))) return "textureless";
  if (!(vc->final_cost <= vc->initial_cost)) return "cost did not drop";
  if (!WellDetermined(problem, motion, summary.final_cost, n, options, covariance)) {
    return "ill-determined";
  }
  return nullptr;
}

// One view against the running label, coarse to fine.
Solve AlignView(const std::vector<Layer>& label, const std::vector<Layer>& view,
                const CellFrame& frame, const Motion& prediction, ViewCorrection bounds,
                const PoseRefineOptions& options) {
  Solve out;
  out.correction = std::move(bounds);
  ViewCorrection& vc = out.correction;
  const Eigen::Vector2d centre = OverlapCentre(label[0], view[0], frame);
  out.centre = centre;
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
      auto* cost = new AlignResidual(&interpolator, &view[l].usable, frame, scale, p - centre,
                                     centre, label[l].grey.at<float>(cell.row, cell.col));
      problem.AddResidualBlock(cost, loss.get(), motion, exposure);
    }
    BoundAlignment(&problem, motion, exposure, hi);
    const ceres::Solver::Summary summary =
        SolveQuietly(&problem, motion, hi, options.bound_patience);
    vc.iterations += static_cast<int>(summary.iterations.size());
    if (!summary.IsSolutionUsable()) {
      vc.fallback = "solver failed";
      return out;
    }
    if (l > 0) continue;
    if (const char* why = JudgeFinest(&problem, summary, cells, label[0], motion, hi, options, &vc,
                                      &out.covariance)) {
      vc.fallback = why;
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

namespace {

// Where view j stands in road frame i (x, y).
Eigen::Vector2d RoadPosition(const RoadPlane& plane, const Pose& vehicle_j_from_vehicle_i) {
  return (plane.RoadFromVehicle() * vehicle_j_from_vehicle_i.inverse()).translation().head<2>();
}

Motion ToMotion(const Eigen::Vector3d& x) { return {x[0], x[1], x[2]}; }

// The correction held to the view's bounds (about the centre it was judged at).
Eigen::Vector3d Bounded(const Eigen::Vector3d& x, const ViewCorrection& vc,
                        const Eigen::Vector2d& centre) {
  Eigen::Vector3d m = CorrectionToCentred(x, centre);
  m[0] = std::clamp(m[0], -vc.max_yaw, vc.max_yaw);
  for (int i = 1; i < 3; ++i) m[i] = std::clamp(m[i], -vc.max_shift, vc.max_shift);
  return CorrectionFromCentred(m, centre);
}

// A view's correction before it is solved: its bounds.
ViewCorrection ViewBounds(const LabelCandidate& candidate, const PoseRefineOptions& options) {
  const double travelled = candidate.vehicle_j_from_vehicle_i.translation().norm();
  ViewCorrection bounds;
  bounds.frame_offset = candidate.frame_offset;
  bounds.max_shift = options.max_shift_floor + options.max_shift_share * travelled;
  bounds.max_yaw = (options.max_yaw_floor_deg + options.max_yaw_per_m_deg * travelled) * kDeg;
  return bounds;
}

// One view's pass: its bounds, its alignment against the running label.
Solve AlignCandidate(const BevMapper& coarse, const RunningLabel& running,
                     const LabelCandidate& candidate, const Motion& prediction,
                     const PoseRefineOptions& options) {
  const BevGrid& grid = coarse.grid();
  const CellFrame frame{grid.x_max, grid.y_min, grid.resolution};
  const ViewCorrection bounds = ViewBounds(candidate, options);
  cv::Mat grey, weight;
  BevSamplingMap map;
  // Matched footprints: the grey comes from SampleMatched alone.
  SampleView(coarse, *candidate.pyramid, candidate.vehicle_j_from_vehicle_i,
             options.match_footprints ? nullptr : &grey, &weight, &map);
  if (options.match_footprints) {
    SampleMatched(coarse, *candidate.pyramid, map, running.kernel(), &grey);
  }
  Solve solve = AlignView(
      MakePyramid(running.grey(), running.weight(), options.levels, kMinLabelWeight, options.blur),
      MakePyramid(grey, weight, options.levels, kMinWeight, options.blur), frame, prediction,
      bounds, options);
  if (!options.match_footprints) {
    solve.vo_grey = grey;
    solve.vo_weight = weight;
  }
  return solve;
}

// Adds refined view j to the running label at its corrected pose.
void AddToRunning(const BevMapper& coarse, const LabelCandidate& candidate, const Motion& m,
                  const Solve& solve, bool match, RunningLabel* running) {
  const double gain = std::exp(solve.exposure[0]), bias = solve.exposure[1];
  if (match) {
    // Sampled afresh at the corrected pose, with its own footprint, and
    // its kernels there.
    cv::Mat grey, weight;
    BevSamplingMap map;
    SampleView(coarse, *candidate.pyramid, candidate.vehicle_j_from_vehicle_i, &grey, &weight,
               &map);
    running->Add(grey * gain + bias, weight, MapKernels(map));
  } else {  // view j at its VO pose, moved
    const BevGrid& grid = coarse.grid();
    const CellFrame frame{grid.x_max, grid.y_min, grid.resolution};
    running->Add(WarpToLabel(solve.vo_grey, m, frame, cv::INTER_LINEAR) * gain + bias,
                 WarpToLabel(solve.vo_weight, m, frame, cv::INTER_LINEAR));
  }
}

// A chain step: the view's indices into the candidates and stats.views,
// and the centre its bounds are judged at.
struct ChainLink {
  size_t candidate, view;
  Eigen::Vector2d centre;
};

// Whether the chain applies its smoothed correction to a view: the refined
// ones, and (fallback_follows_chain) those that kept VO for want of texture
// or a plausible fit; a view beyond its bound keeps VO (its VO step is off,
// not the chain).
bool FollowsChain(const LabelCandidate& candidate, const ViewCorrection& vc,
                  const PoseRefineOptions& options) {
  if (candidate.pyramid == nullptr) return false;
  return vc.refined || vc.followed ||
         (options.fallback_follows_chain && vc.fallback != kOnTheBound);
}

// Squared Mahalanobis distance of a smoothed correction from zero.
double Significance(const CorrectionChain::Posterior& posterior) {
  if (posterior.x.isZero(0.0)) return 0.0;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(posterior.p);
  // An uncertainty the solve cannot use: never taken as insignificant.
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) {
    return std::numeric_limits<double>::infinity();
  }
  const double d = posterior.x.dot(ldlt.solve(posterior.x));
  return std::isfinite(d) ? d : std::numeric_limits<double>::infinity();
}

// The window keeps VO (vo_gate): every view back at its VO pose. A view
// left out on its bound stays out: its alignment found VO off by more than
// the bound, which a glitch does among exact steps.
void KeepVo(const std::vector<Pose>& vo, std::vector<LabelCandidate>* candidates,
            PoseRefineStats* stats) {
  for (size_t k = 1; k < candidates->size(); ++k) {
    (*candidates)[k].vehicle_j_from_vehicle_i = vo[k];
  }
  for (ViewCorrection& vc : stats->views) {
    vc.yaw = 0.0;
    vc.shift = 0.0;
  }
  stats->kept_vo = true;
}

// The chain's smoothed corrections onto the views that follow it, or VO
// throughout when none of them is significant (vo_gate).
void ApplySmoothed(const RoadPlane& plane, const CorrectionChain& chain,
                   const std::vector<ChainLink>& links, const std::vector<Pose>& vo,
                   const PoseRefineOptions& options, std::vector<LabelCandidate>* candidates,
                   PoseRefineStats* stats) {
  const std::vector<CorrectionChain::Posterior> smoothed = chain.SmoothedPosteriors();
  for (size_t s = 0; s < links.size(); ++s) {
    if (!FollowsChain((*candidates)[links[s].candidate], stats->views[links[s].view], options)) {
      continue;
    }
    stats->significance = std::max(stats->significance, Significance(smoothed[s]));
  }
  if (options.vo_gate > 0 && stats->significance <= options.vo_gate) {
    KeepVo(vo, candidates, stats);
    return;
  }
  for (size_t s = 0; s < links.size(); ++s) {
    LabelCandidate& candidate = (*candidates)[links[s].candidate];
    ViewCorrection& vc = stats->views[links[s].view];
    if (!FollowsChain(candidate, vc, options)) continue;
    const Eigen::Vector3d x = Bounded(smoothed[s].x, vc, links[s].centre);
    if (x.isZero(0.0)) continue;  // nothing measured: exactly VO
    candidate.vehicle_j_from_vehicle_i =
        ApplyRoadCorrection(vo[links[s].candidate], plane, x[0], x[1], x[2]);
    const Eigen::Vector3d centred = CorrectionToCentred(x, links[s].centre);
    vc.yaw = x[0];
    vc.shift = std::hypot(centred[1], centred[2]);
  }
}

void Summarise(PoseRefineStats* stats) {
  for (const ViewCorrection& v : stats->views) {
    if (!v.refined) continue;
    stats->mean_shift += v.shift;
    stats->max_shift = std::max(stats->max_shift, v.shift);
    stats->max_yaw = std::max(stats->max_yaw, std::abs(v.yaw));
    stats->mean_final_cost += v.final_cost;
  }
  if (stats->refined > 0) {
    stats->mean_shift /= stats->refined;
    stats->mean_final_cost /= stats->refined;
  }
}

// The last candidate with an image (the window's far end: always aligned).
size_t LastSeen(const std::vector<LabelCandidate>& candidates) {
  size_t last = 0;
  for (size_t k = 0; k < candidates.size(); ++k) {
    if (candidates[k].pyramid != nullptr) last = k;
  }
  return last;
}

// One label window's refinement, view by view along the window. With the
// chain and align_spacing, views between keyframes are deferred: a keyframe
// whose alignment holds places them by the chain; one that finds VO jumped
// (the chain restarts, or it runs into its bound) has them aligned first,
// one by one, so that a glitch between keyframes is found where it is.
class WindowRefiner {
 public:
  WindowRefiner(const BevMapper& coarse, std::vector<LabelCandidate>* candidates,
                const PoseRefineOptions& options)
      : coarse_(coarse),
        candidates_(*candidates),
        options_(options),
        running_(coarse.grid().rows(), coarse.grid().cols()),
        chain_(StepNoise{options.step_noise_share, options.step_noise_floor,
                         options.step_noise_yaw_deg * kDeg, options.scale_prior,
                         options.scale_step}) {
    for (const LabelCandidate& c : candidates_) vo_.push_back(c.vehicle_j_from_vehicle_i);
  }

  PoseRefineStats Run() {
    AddAnchor();
    std::vector<size_t> pending;                            // views since the last keyframe
    Eigen::Vector2d keyframe_at = Eigen::Vector2d::Zero();  // frame i
    const size_t last = LastSeen(candidates_);
    for (size_t k = 1; k < candidates_.size(); ++k) {
      if (candidates_[k].pyramid == nullptr) continue;
      if (!options_.chain) {
        Commit(k, Align(k));
        continue;
      }
      const Eigen::Vector2d position = Position(k);
      if (k != last && (position - keyframe_at).norm() < options_.align_spacing) {
        pending.push_back(k);
        continue;
      }
      keyframe_at = position;
      Keyframe(pending, k);
      pending.clear();
    }
    if (options_.chain) {
      ApplySmoothed(coarse_.plane(), chain_, links_, vo_, options_, &candidates_, &stats_);
    }
    Summarise(&stats_);
    return stats_;
  }

 private:
  void AddAnchor() {
    cv::Mat grey, weight;
    BevSamplingMap map;
    SampleView(coarse_, *candidates_[0].pyramid, candidates_[0].vehicle_j_from_vehicle_i, &grey,
               &weight, &map);
    running_.Add(grey, weight, options_.match_footprints ? MapKernels(map) : cv::Mat());
  }

  Eigen::Vector2d Position(size_t k) const { return RoadPosition(coarse_.plane(), vo_[k]); }

  // The chain's step to view k; its prediction for view k.
  static Motion StepTo(CorrectionChain* chain, Eigen::Vector2d* previous,
                       const Eigen::Vector2d& position) {
    chain->Step(*previous, position);
    *previous = position;
    return ToMotion(chain->Current());
  }

  // What becomes of the views between two keyframes.
  enum class Between { kFollow, kBeyondTheBound, kAlign };

  // Keyframe k after the pending views: tried at the chain's prediction
  // over them; where VO held, they follow the chain, else each is aligned.
  void Keyframe(const std::vector<size_t>& pending, size_t k) {
    CorrectionChain trial = chain_;
    Eigen::Vector2d previous = previous_;
    for (size_t p : pending) StepTo(&trial, &previous, Position(p));
    Solve solve = Align(k, StepTo(&trial, &previous, Position(k)));
    // VO beyond the bound on both sides (after a glitch it stays so): the
    // views between are, too.
    const Between between = !Jumped(solve, &trial) ? Between::kFollow
                            : OnTheBound(solve.correction) && LastOnTheBound()
                                ? Between::kBeyondTheBound
                                : Between::kAlign;
    const int refined = stats_.refined;
    for (size_t p : pending) {
      prediction_ = StepTo(&chain_, &previous_, Position(p));
      switch (between) {
        case Between::kFollow:
          Follow(p);
          break;
        case Between::kBeyondTheBound:
          Commit(p, BeyondTheBound(p));
          break;
        case Between::kAlign:
          Commit(p, Align(p));
          break;
      }
    }
    // A keyframe that converged keeps its solve (a glitch is before it); one
    // on its bound is tried again where the views before it moved the
    // chain's prediction.
    prediction_ = StepTo(&chain_, &previous_, Position(k));
    const bool again = !solve.correction.refined && stats_.refined > refined;
    Commit(k, again ? Align(k) : std::move(solve));
  }

  // Whether the last view committed was left on its bound (a followed view
  // is always followed by its committed keyframe).
  bool LastOnTheBound() const { return !stats_.views.empty() && OnTheBound(stats_.views.back()); }

  static bool OnTheBound(const ViewCorrection& vc) {
    return !vc.refined && vc.fallback == kOnTheBound;
  }

  // View k between two keyframes beyond their bounds, not aligned.
  Solve BeyondTheBound(size_t k) const {
    Solve solve;
    solve.correction = ViewBounds(candidates_[k], options_);
    solve.correction.fallback = kOnTheBound;
    solve.centre = keyframe_centre_;
    return solve;
  }

  // Whether the alignment found VO off beyond the chain's walk: on its
  // bound, or a measurement that restarts the chain (measured on *trial).
  bool Jumped(const Solve& solve, CorrectionChain* trial) const {
    const ViewCorrection& vc = solve.correction;
    if (!vc.refined) return OnTheBound(vc);
    return !trial->Measure(Measurement(solve), MeasurementCovariance(solve), options_.jump_gate);
  }

  Solve Align(size_t k, const Motion& prediction) const {
    return AlignCandidate(coarse_, running_, candidates_[k], prediction, options_);
  }
  Solve Align(size_t k) const { return Align(k, prediction_); }

  static Eigen::Vector3d Measurement(const Solve& solve) {
    return {solve.motion.yaw, solve.motion.tx, solve.motion.ty};
  }
  Eigen::Matrix3d MeasurementCovariance(const Solve& solve) const {
    return options_.measurement_inflation *
           CovarianceFromCentred(solve.covariance, solve.motion.yaw, solve.centre);
  }

  // View k between keyframes: placed by the chain (ApplySmoothed).
  void Follow(size_t k) {
    ViewCorrection vc = ViewBounds(candidates_[k], options_);
    vc.followed = true;
    links_.push_back({k, stats_.views.size(), keyframe_centre_});
    stats_.views.push_back(vc);
    ++stats_.followed;
  }

  // View k's alignment taken: recorded, fused into the chain and, refined,
  // into the running label at its corrected pose.
  void Commit(size_t k, Solve solve) {
    LabelCandidate& candidate = candidates_[k];
    ViewCorrection& vc = solve.correction;
    if (!vc.refined && options_.drop_on_bound && vc.fallback == kOnTheBound) {
      vc.dropped = true;
      candidate.pyramid = nullptr;
      ++stats_.dropped;
    }
    if (options_.chain) links_.push_back({k, stats_.views.size(), solve.centre});
    keyframe_centre_ = solve.centre;
    stats_.views.push_back(vc);
    if (!vc.refined) {
      ++stats_.fallbacks;
      return;  // stays out of the running label (and keeps VO unless it follows the chain)
    }
    Motion m = solve.motion;
    if (options_.chain) {
      chain_.Measure(Measurement(solve), MeasurementCovariance(solve), options_.jump_gate);
      m = ToMotion(Bounded(chain_.Current(), vc, solve.centre));
    }
    candidate.vehicle_j_from_vehicle_i =
        ApplyRoadCorrection(vo_[k], coarse_.plane(), m.yaw, m.tx, m.ty);
    AddToRunning(coarse_, candidate, m, solve, options_.match_footprints, &running_);
    if (!options_.chain) prediction_ = m;
    ++stats_.refined;
  }

  const BevMapper& coarse_;
  std::vector<LabelCandidate>& candidates_;
  const PoseRefineOptions& options_;
  RunningLabel running_;
  std::vector<Pose> vo_;
  CorrectionChain chain_;
  std::vector<ChainLink> links_;  // one per chain step
  PoseRefineStats stats_;
  Eigen::Vector2d previous_ = Eigen::Vector2d::Zero();  // frame i
  // VO errors grow smoothly along the window: the last correction predicts the next.
  Motion prediction_;
  Eigen::Vector2d keyframe_centre_ = Eigen::Vector2d::Zero();
};

}  // namespace

PoseRefineStats RefineViewPoses(const BevMapper& coarse, std::vector<LabelCandidate>* candidates,
                                const PoseRefineOptions& options) {
  options.Validate();
  if (candidates->empty() || (*candidates)[0].pyramid == nullptr) return {};
  return WindowRefiner(coarse, candidates, options).Run();
}

}  // namespace bipm
