#include "bev/correction_filter.h"

#include <Eigen/Dense>
#include <cmath>

namespace bipm {
namespace {

// R(yaw) c.
Eigen::Vector2d Rotated(double yaw, const Eigen::Vector2d& c) {
  const double co = std::cos(yaw), s = std::sin(yaw);
  return {co * c.x() - s * c.y(), s * c.x() + co * c.y()};
}

// d(R(yaw) c) / d yaw.
Eigen::Vector2d RotatedDerivative(double yaw, const Eigen::Vector2d& c) {
  const double co = std::cos(yaw), s = std::sin(yaw);
  return {-s * c.x() - co * c.y(), co * c.x() - s * c.y()};
}

}  // namespace

Eigen::Vector3d CorrectionFromCentred(const Eigen::Vector3d& centred, const Eigen::Vector2d& c) {
  const Eigen::Vector2d t = centred.tail<2>() + c - Rotated(centred[0], c);
  return {centred[0], t.x(), t.y()};
}

Eigen::Vector3d CorrectionToCentred(const Eigen::Vector3d& correction, const Eigen::Vector2d& c) {
  const Eigen::Vector2d t = correction.tail<2>() - c + Rotated(correction[0], c);
  return {correction[0], t.x(), t.y()};
}

Eigen::Matrix3d CovarianceFromCentred(const Eigen::Matrix3d& centred, double yaw,
                                      const Eigen::Vector2d& c) {
  Eigen::Matrix3d j = Eigen::Matrix3d::Identity();
  j.block<2, 1>(1, 0) = -RotatedDerivative(yaw, c);
  return j * centred * j.transpose();
}

void CorrectionChain::Step(const Eigen::Vector2d& from, const Eigen::Vector2d& to) {
  Entry e;
  e.f.setIdentity();
  e.f.block<2, 1>(1, 3) = -(to - from);
  // Frame i, the anchor: no correction, the scale unknown.
  Vector4 x = Vector4::Zero();
  Matrix4 p = Matrix4::Zero();
  p(3, 3) = noise_.scale_prior * noise_.scale_prior;
  if (!steps_.empty()) {
    x = steps_.back().x;
    p = steps_.back().p;
  }
  e.x_pred = e.f * x;
  e.p_pred = e.f * p * e.f.transpose();
  // A yaw eps about `from` moves the road by t = from - R(eps) from.
  const Vector4 g(1.0, from.y(), -from.x(), 0.0);
  const double sigma_t = noise_.share * (to - from).norm() + noise_.floor;
  e.p_pred += noise_.yaw * noise_.yaw * g * g.transpose();
  e.p_pred(1, 1) += sigma_t * sigma_t;
  e.p_pred(2, 2) += sigma_t * sigma_t;
  e.p_pred(3, 3) += noise_.scale_step * noise_.scale_step;
  e.x = e.x_pred;
  e.p = e.p_pred;
  steps_.push_back(e);
}

bool CorrectionChain::Measure(const Eigen::Vector3d& correction, const Eigen::Matrix3d& covariance,
                              double gate) {
  Entry& e = steps_.back();
  const Eigen::Vector3d innovation = correction - e.x_pred.head<3>();
  const Eigen::Matrix3d s = e.p_pred.topLeftCorner<3, 3>() + covariance;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(s);
  const double distance = innovation.dot(ldlt.solve(innovation));
  if (!(distance <= gate)) {
    // The walk restarts at the measurement; the scale keeps its estimate.
    e.x.head<3>() = correction;
    e.p.setZero();
    e.p.topLeftCorner<3, 3>() = covariance;
    e.p(3, 3) = e.p_pred(3, 3);
    e.restarted = true;
    return false;
  }
  const Eigen::Matrix<double, 4, 3> pht = e.p_pred.leftCols<3>();
  const Eigen::Matrix<double, 4, 3> gain = ldlt.solve(pht.transpose()).transpose();  // P H^T S^-1
  e.x = e.x_pred + gain * innovation;
  e.p = e.p_pred - gain * pht.transpose();
  e.p = 0.5 * (e.p + e.p.transpose()).eval();
  return true;
}

std::vector<Eigen::Vector3d> CorrectionChain::Smoothed() const {
  std::vector<Eigen::Vector3d> out;
  for (const Posterior& p : SmoothedPosteriors()) out.push_back(p.x);
  return out;
}

std::vector<CorrectionChain::Posterior> CorrectionChain::SmoothedPosteriors() const {
  std::vector<Posterior> out(steps_.size());
  if (steps_.empty()) return out;
  Vector4 next_x = steps_.back().x;
  Matrix4 next_p = steps_.back().p;
  out.back() = {next_x.head<3>(), next_p.topLeftCorner<3, 3>()};
  for (size_t k = steps_.size() - 1; k-- > 0;) {
    const Entry& next = steps_[k + 1];
    Vector4 x = steps_[k].x;
    Matrix4 p = steps_[k].p;
    if (!next.restarted) {  // nothing carries back over a jump
      // C = P F^T (P_pred,next)^-1; x_s = x + C (x_s,next - x_pred,next),
      // P_s = P + C (P_s,next - P_pred,next) C^T.
      const Matrix4 reg = next.p_pred + 1e-18 * Matrix4::Identity();
      const Matrix4 gain = reg.ldlt().solve(next.f * steps_[k].p).transpose();
      x += gain * (next_x - next.x_pred);
      p += gain * (next_p - next.p_pred) * gain.transpose();
      p = 0.5 * (p + p.transpose()).eval();
    }
    next_x = x;
    next_p = p;
    out[k] = {x.head<3>(), p.topLeftCorner<3, 3>()};
  }
  return out;
}

}  // namespace bipm
