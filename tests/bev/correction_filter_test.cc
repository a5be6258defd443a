// The chain filter of the views' road-plane corrections
// (lib/bev/correction_filter.h): coordinates, noise model, fusion, restarts
// and smoothing against closed forms and simulated walks.
#include "bev/correction_filter.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

namespace bipm {
namespace {

// p -> R(yaw) p + t.
Eigen::Vector2d Apply(const Eigen::Vector3d& x, const Eigen::Vector2d& p) {
  const double c = std::cos(x[0]), s = std::sin(x[0]);
  return Eigen::Vector2d(c * p.x() - s * p.y(), s * p.x() + c * p.y()) + x.tail<2>();
}

TEST(CorrectionFilter, CentredFormMovesTheCentreByItsShift) {
  const Eigen::Vector2d c(24.0, -1.5);
  const Eigen::Vector3d centred(0.004, 0.03, -0.02);
  const Eigen::Vector3d x = CorrectionFromCentred(centred, c);
  // About its centre: the centre moves by the shift alone.
  EXPECT_TRUE((Apply(x, c) - c).isApprox(centred.tail<2>(), 1e-12));
  EXPECT_TRUE(CorrectionToCentred(x, c).isApprox(centred, 1e-12));
}

TEST(CorrectionFilter, CovarianceFollowsTheNumericalJacobian) {
  const Eigen::Vector2d c(30.0, 2.0);
  const Eigen::Vector3d centred(0.002, 0.01, 0.005);
  Eigen::Matrix3d jacobian;
  for (int i = 0; i < 3; ++i) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[i] = 1e-7;
    jacobian.col(i) =
        (CorrectionFromCentred(centred + d, c) - CorrectionFromCentred(centred - d, c)) / 2e-7;
  }
  Eigen::Matrix3d cov;
  cov << 1e-6, 2e-7, 0, 2e-7, 4e-4, 1e-5, 0, 1e-5, 9e-4;
  const Eigen::Matrix3d expected = jacobian * cov * jacobian.transpose();
  EXPECT_TRUE(CovarianceFromCentred(cov, centred[0], c).isApprox(expected, 1e-6));
}

TEST(CorrectionFilter, StepNoiseIsAYawAboutThePreviousView) {
  CorrectionChain chain(StepNoise{0.0, 0.0, 1e-3});
  chain.Step(Eigen::Vector2d::Zero(), Eigen::Vector2d(10, 0));
  chain.Step(Eigen::Vector2d(10, 0), Eigen::Vector2d(11, 0));
  // Step 1 from the origin adds yaw only; step 2 a yaw about (10, 0), which
  // moves the origin across by -10 eps: cov(yaw, ty) = -10 var.
  const Eigen::Matrix3d p = chain.CurrentCovariance();
  EXPECT_NEAR(p(0, 0), 2e-6, 1e-15);
  EXPECT_NEAR(p(0, 2), -10e-6, 1e-15);
  EXPECT_NEAR(p(2, 2), 100e-6, 1e-12);
  EXPECT_NEAR(p(1, 1), 0.0, 1e-15);
}

// A walk drawn from the chain's own model (2 mm a step), measured with 2 cm
// of noise at every view: the filtered estimates are far closer to it than
// the measurements, and the smoothed ones closer still.
TEST(CorrectionFilter, NoisyMeasurementsOfAWalkAverageOut) {
  std::mt19937 rng(7);
  std::normal_distribution<double> gauss;
  const double step = 0.002, sigma = 0.02;
  CorrectionChain chain(StepNoise{0.0, step, 0.0});
  const Eigen::Matrix3d cov = Eigen::Vector3d(1e-8, sigma * sigma, sigma * sigma).asDiagonal();
  Eigen::Vector3d truth = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> walk;
  double raw = 0, filtered = 0;
  const int n = 200;
  for (int k = 0; k < n; ++k) {
    chain.Step(Eigen::Vector2d(0.5 * k, 0), Eigen::Vector2d(0.5 * (k + 1), 0));
    truth[1] += step * gauss(rng);
    truth[2] += step * gauss(rng);
    walk.push_back(truth);
    const Eigen::Vector3d z = truth + Eigen::Vector3d(0, sigma * gauss(rng), sigma * gauss(rng));
    EXPECT_TRUE(chain.Measure(z, cov, 1e6));
    raw += (z - truth).squaredNorm();
    filtered += (chain.Current() - truth).squaredNorm();
  }
  const std::vector<Eigen::Vector3d> smoothed = chain.Smoothed();
  double smooth = 0;
  for (int k = 0; k < n; ++k) smooth += (smoothed[k] - walk[k]).squaredNorm();
  raw = std::sqrt(raw / n);
  filtered = std::sqrt(filtered / n);
  smooth = std::sqrt(smooth / n);
  EXPECT_LT(filtered, 0.4 * raw);
  EXPECT_LT(smooth, 0.8 * filtered);
}

TEST(CorrectionFilter, AJumpRestartsTheChainAndNothingCarriesBackOverIt) {
  CorrectionChain chain(StepNoise{0.01, 0.003, 1e-4});
  const Eigen::Matrix3d cov = Eigen::Vector3d(1e-8, 1e-4, 1e-4).asDiagonal();
  chain.Step({0, 0}, {1, 0});
  EXPECT_TRUE(chain.Measure({0, 0.01, 0}, cov, 16.3));
  const Eigen::Vector3d before = chain.Current();
  chain.Step({1, 0}, {2, 0});
  const Eigen::Vector3d glitch(0, 0.2, 0.1);  // 20 cm: 20 sigma
  EXPECT_FALSE(chain.Measure(glitch, cov, 16.3));
  EXPECT_TRUE(chain.Current().isApprox(glitch));
  chain.Step({2, 0}, {3, 0});
  EXPECT_TRUE(chain.Measure({0, 0.21, 0.1}, cov, 16.3));
  const std::vector<Eigen::Vector3d> smoothed = chain.Smoothed();
  ASSERT_EQ(smoothed.size(), 3u);
  EXPECT_TRUE(smoothed[0].isApprox(before));
  EXPECT_GT(smoothed[2][1], 0.2);
}

// The smoother's posteriors against the batch solution of the same linear
// problem: a walk in ty from the anchor (x_0 = 0, steps of variance q),
// each view measured with variance r (one view unmeasured). Normal
// equations H x = b with H tridiagonal; the posterior covariance is H^-1.
TEST(CorrectionFilter, SmoothedPosteriorsAreTheBatchSolution) {
  const double q = 0.003 * 0.003, r = 0.01 * 0.01;
  const std::vector<double> z = {0.004, -0.002, 0.0, 0.011, 0.007, 0.015};
  const int n = static_cast<int>(z.size()), unmeasured = 2;
  CorrectionChain chain(StepNoise{0.0, 0.003, 0.0});
  const Eigen::Matrix3d cov = Eigen::Vector3d(1e-6, 1e-6, r).asDiagonal();
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
  for (int k = 0; k < n; ++k) {
    chain.Step(Eigen::Vector2d(k, 0), Eigen::Vector2d(k + 1, 0));
    h(k, k) += 1 / q;  // the step into view k
    if (k > 0) {
      h(k - 1, k - 1) += 1 / q;
      h(k - 1, k) -= 1 / q;
      h(k, k - 1) -= 1 / q;
    }
    if (k == unmeasured) continue;
    h(k, k) += 1 / r;
    b[k] += z[k] / r;
    // yaw and tx measured at 0 with their own variances: independent of ty.
    EXPECT_TRUE(chain.Measure(Eigen::Vector3d(0, 0, z[k]), cov, 1e6));
  }
  const Eigen::MatrixXd posterior = h.inverse();
  const Eigen::VectorXd mean = posterior * b;
  const std::vector<CorrectionChain::Posterior> smoothed = chain.SmoothedPosteriors();
  ASSERT_EQ(static_cast<int>(smoothed.size()), n);
  for (int k = 0; k < n; ++k) {
    EXPECT_NEAR(smoothed[k].x[2], mean[k], 1e-9) << "view " << k;
    EXPECT_NEAR(smoothed[k].p(2, 2), posterior(k, k), 1e-12) << "view " << k;
    EXPECT_NEAR(smoothed[k].p(1, 2), 0.0, 1e-15) << "view " << k;
  }
  // Smoothed() is the same means.
  const std::vector<Eigen::Vector3d> means = chain.Smoothed();
  for (int k = 0; k < n; ++k) EXPECT_EQ(means[k], smoothed[k].x);
}

// A view with no measurement of its own lies between its measured
// neighbours after smoothing, and at the last one's estimate before.
TEST(CorrectionFilter, AnUnmeasuredViewIsBridgedByItsNeighbours) {
  CorrectionChain chain(StepNoise{0.0, 0.01, 0.0});
  const Eigen::Matrix3d cov = Eigen::Vector3d(1e-10, 1e-6, 1e-6).asDiagonal();
  chain.Step({0, 0}, {1, 0});
  chain.Measure({0, 0.00, 0}, cov, 1e6);
  chain.Step({1, 0}, {2, 0});
  const Eigen::Vector3d predicted = chain.Current();
  chain.Step({2, 0}, {3, 0});
  chain.Measure({0, 0.02, 0}, cov, 1e6);
  EXPECT_NEAR(predicted[1], 0.0, 1e-3);
  const std::vector<Eigen::Vector3d> smoothed = chain.Smoothed();
  EXPECT_NEAR(smoothed[1][1], 0.01, 1e-3);  // equal steps: halfway
}

}  // namespace
}  // namespace bipm
