// The road-plane corrections of a label's views as one chain (issue 16).
//
// VO's error enters step by step: a wrong step k -> k+1 moves every later
// view by the same rigid motion of the road plane. So the correction D_j of
// view j (p -> R(yaw) p + t in road frame i, about its origin) is a random
// walk along the window. Each step adds a translation of share * step + floor
// (noise) and a yaw about the previous view's position; VO's scale error,
// a state of its own, moves the road by -s times the step.
// The photometric alignment of view j is a noisy measurement of D_j. A Kalman
// filter fuses it with the walk's prediction from the views before, and a
// Rauch-Tung-Striebel pass carries the later views' evidence back. A
// measurement far outside its prediction (a VO glitch: one step off by much
// more than the noise) restarts the walk from it. Linear in (yaw, tx, ty):
// the corrections are a degree and a few decimetres at most.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace bipm {

// The VO error one step adds, per view step.
struct StepNoise {
  double share = 0.0;  // translation, share of the step's length
  double floor = 0.0;  // translation (m)
  double yaw = 0.0;    // radians
  // VO's scale error s (the step's length times 1 + s), a state of the
  // chain: its prior standard deviation and its change per step.
  double scale_prior = 0.0;
  double scale_step = 0.0;
};

// A correction (yaw, tx, ty) about the origin of road frame i from one
// about centre c, (yaw, t') with t = t' + c - R(yaw) c, and its covariance.
Eigen::Vector3d CorrectionFromCentred(const Eigen::Vector3d& centred, const Eigen::Vector2d& c);
Eigen::Matrix3d CovarianceFromCentred(const Eigen::Matrix3d& centred, double yaw,
                                      const Eigen::Vector2d& c);
Eigen::Vector3d CorrectionToCentred(const Eigen::Vector3d& correction, const Eigen::Vector2d& c);

class CorrectionChain {
 public:
  explicit CorrectionChain(const StepNoise& noise) : noise_(noise) {}

  // The next view, at road position `to`; the previous one was at `from`
  // (frame i, the anchor, has D = 0 exactly at the origin).
  void Step(const Eigen::Vector2d& from, const Eigen::Vector2d& to);
  // Fuses a measurement of the current view's correction. Beyond the gate
  // (squared Mahalanobis distance of the innovation) the walk restarts from
  // the measurement alone; returns false then.
  bool Measure(const Eigen::Vector3d& correction, const Eigen::Matrix3d& covariance, double gate);

  Eigen::Vector3d Current() const { return steps_.back().x.head<3>(); }
  Eigen::Matrix3d CurrentCovariance() const { return steps_.back().p.topLeftCorner<3, 3>(); }
  double CurrentScale() const { return steps_.back().x[3]; }
  // The smoothed corrections of the views, in Step order.
  std::vector<Eigen::Vector3d> Smoothed() const;
  // The same with their posterior covariances (Rauch-Tung-Striebel).
  struct Posterior {
    Eigen::Vector3d x;
    Eigen::Matrix3d p;
  };
  std::vector<Posterior> SmoothedPosteriors() const;

 private:
  using Vector4 = Eigen::Matrix<double, 4, 1>;
  using Matrix4 = Eigen::Matrix<double, 4, 4>;
  // State (yaw, tx, ty, s): a step of VO length d moves the road by -s d.
  struct Entry {
    Vector4 x_pred, x;  // predicted, filtered
    Matrix4 p_pred, p;
    Matrix4 f;  // transition from the previous entry
    bool restarted = false;
  };
  StepNoise noise_;
  std::vector<Entry> steps_;
};

}  // namespace bipm
