// The joint photometric fit (lib/bev/exposure_fit.h) against its own model:
// observations generated from known radiances, exposures, vignetting and
// haze along a drive, with and without a vehicle that drives ahead of the
// camera and hides part of every view for most of the window.
#include "bev/exposure_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <random>
#include <vector>

namespace bipm {
namespace exposure_fit_test {

constexpr int kRows = 32, kCols = 40, kViews = 60;
constexpr double kStep = 0.55;  // metres per frame (9 m/s at 16 Hz)
constexpr double kB1 = -0.25, kB2 = 0.05;
// No haze: on a straight drive a haze slope is nearly an exposure drift
// linear in time, so only its absence can be checked.
const cv::Vec3d kBeta(0, 0, 0);

struct Drive {
  std::vector<ExposureObservation> observations;
  std::vector<cv::Vec3d> log_gain;  // the truth, view 0 = 0
};

std::vector<cv::Vec3d> RandomRadiance(std::mt19937* rng) {
  std::uniform_real_distribution<double> albedo(60.0, 170.0);
  std::vector<cv::Vec3d> radiance(kRows * kCols);
  for (auto& l : radiance) l = cv::Vec3d(albedo(*rng), albedo(*rng), albedo(*rng));
  return radiance;
}

// Cell row -> range in the label frame (4-36 m); view k sees it
// travelled(k) nearer, while it is between 4 and 36 m ahead. r2 grows as the
// range falls (lower in the image) and towards the sides. Where
// occluder(k, row, col, range) gives a colour, a vehicle hides the road; it
// is seen through the same exposure and lens.
template <typename Travelled, typename Occluder>
void Observe(std::mt19937* rng, const std::vector<cv::Vec3d>& radiance, Travelled travelled,
             Occluder occluder, Drive* d) {
  std::normal_distribution<double> noise(0.0, 0.01);
  for (int k = 0; k < kViews; ++k) {
    for (int row = 0; row < kRows; ++row) {
      const double range = 4.0 + 32.0 * (kRows - row - 0.5) / kRows - travelled(k);
      if (range < 4.0 || range > 36.0) continue;
      for (int col = 0; col < kCols; ++col) {
        const double lateral = (col - kCols / 2 + 0.5) / kCols;
        ExposureObservation o;
        o.view = k;
        o.cell = row * kCols + col;
        o.range = static_cast<float>(range);
        o.r2 = static_cast<float>(0.1 + 4.0 / range + 1.5 * lateral * lateral);
        const std::optional<cv::Vec3d> vehicle = occluder(k, row, col, range);
        for (int c = 0; c < 3; ++c) {
          const double lens = kB1 * o.r2 + kB2 * o.r2 * o.r2;
          const double value = vehicle
                                   ? (*vehicle)[c] * std::exp(d->log_gain[k][c] + lens)
                                   : std::exp(std::log(radiance[o.cell][c]) + d->log_gain[k][c] +
                                              lens + kBeta[c] * range + noise(*rng));
          o.bgr[c] = static_cast<float>(std::clamp(value, 0.0, 255.0));
        }
        d->observations.push_back(o);
      }
    }
  }
}

// A drive at kStep per frame with random-walk exposures. With `bus`, a
// vehicle 14-18 m ahead of view k < 48 covers the middle columns from its
// tail to the far edge (its body and what it hides), in a colour far from
// the road's.
Drive MakeDrive(uint32_t seed, bool bus) {
  std::mt19937 rng(seed);
  const std::vector<cv::Vec3d> radiance = RandomRadiance(&rng);
  std::normal_distribution<double> walk(0.0, 0.03);
  Drive d;
  d.log_gain.assign(kViews, cv::Vec3d(0, 0, 0));
  for (int k = 1; k < kViews; ++k) {
    const double common = walk(rng);
    for (int c = 0; c < 3; ++c)
      d.log_gain[k][c] = 0.9 * d.log_gain[k - 1][c] + common + 0.2 * walk(rng);
  }
  Observe(
      &rng, radiance, [](int k) { return kStep * k; },
      [&](int k, int row, int col, double range) -> std::optional<cv::Vec3d> {
        const double bus_tail = 14.0 + 4.0 * std::sin(0.1 * k);
        if (!(bus && k < 48 && range > bus_tail && col >= 16 && col < 26)) return std::nullopt;
        return cv::Vec3d(215, 90, 40) * (1.0 + 0.1 * std::sin(0.7 * row + k));
      },
      &d);
  return d;
}

double MaxGainError(const ExposureModel& m, const Drive& d) {
  std::vector<int> seen(kViews, 0);
  for (const auto& o : d.observations) ++seen[o.view];
  double worst = 0.0;
  for (int k = 0; k < kViews; ++k)
    if (seen[k] >= 4 * kCols)
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(m.log_gain[k][c] - d.log_gain[k][c]));
  return worst;
}

TEST(FitExposureModel, RecoversExposuresVignettingAndHaze) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const Drive d = MakeDrive(seed, false);
    const ExposureModel m = FitExposureModel(d.observations, kViews, kRows * kCols);
    EXPECT_LT(MaxGainError(m, d), 0.01) << "seed " << seed;
    EXPECT_NEAR(m.LogVignetting(1.0), kB1 + kB2, 0.01) << "seed " << seed;
    EXPECT_NEAR(m.beta[0], kBeta[0], 2e-4) << "seed " << seed;
    EXPECT_FALSE(m.shared_held) << "seed " << seed;
  }
}

// A fit whose shared terms no lens or air could produce is done again with
// them held at zero: here the true vignetting is beyond a tightened bound,
// so the terms are held and the exposures absorb what they can of it, while
// the unguarded fit (bounds wide open) recovers everything.
TEST(FitExposureModel, SharedTermsBeyondTheirBoundsAreHeldAtZero) {
  const Drive d = MakeDrive(1, false);
  ExposureFitOptions tight;
  tight.max_corner_vignetting = 0.5 * std::abs(kB1 + kB2);
  const ExposureModel held = FitExposureModel(d.observations, kViews, kRows * kCols, tight);
  EXPECT_TRUE(held.shared_held);
  EXPECT_LT(std::abs(held.LogVignetting(1.0)), 1e-4);  // held by a stiff prior
  EXPECT_LT(std::abs(held.beta[1]), 1e-6);
  EXPECT_GT(MaxGainError(held, d), 0.01);  // the vignetting leaks into them
  EXPECT_LT(MaxGainError(held, d), 0.15);
  ExposureFitOptions open;
  open.max_corner_vignetting = 1e9;
  open.max_haze_slope = 1e9;
  const ExposureModel free = FitExposureModel(d.observations, kViews, kRows * kCols, open);
  EXPECT_FALSE(free.shared_held);
  EXPECT_LT(MaxGainError(free, d), 0.01);
}

// A bus ahead hides about a sixth of most views. Its cells disagree with the
// road seen in the other views by far more than the noise; they must not
// pull the exposures or the vignetting.
TEST(FitExposureModel, AVehicleAheadDoesNotPullTheExposures) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const Drive d = MakeDrive(seed, true);
    const ExposureModel m = FitExposureModel(d.observations, kViews, kRows * kCols);
    EXPECT_LT(MaxGainError(m, d), 0.01) << "seed " << seed;
    EXPECT_NEAR(m.LogVignetting(1.0), kB1 + kB2, 0.01) << "seed " << seed;
  }
}

// The camera stops behind a bus that then stands 8 m ahead and fills most
// of the road: views 0-10 drive up, views 11.. are the standstill (the
// frames in between were skipped as too close). Most cells the two groups
// share show the bus in the later views, so the late views' exposure is
// decided by the minority of cells both groups see as road.
Drive MakeStop(uint32_t seed) {
  std::mt19937 rng(seed);
  const std::vector<cv::Vec3d> radiance = RandomRadiance(&rng);
  Drive d;
  d.log_gain.assign(kViews, cv::Vec3d(0, 0, 0));
  for (int k = 1; k < kViews; ++k)
    for (int c = 0; c < 3; ++c) d.log_gain[k][c] = 0.05 * std::sin(0.2 * k + c);
  Observe(
      &rng, radiance, [](int k) { return kStep * std::min(k, 11); },
      [](int k, int row, int col, double range) -> std::optional<cv::Vec3d> {
        if (!(k > 10 && range > 8.0 && col >= 6 && col < 36)) return std::nullopt;
        return cv::Vec3d(200, 205, 210) * (1.0 + 0.05 * std::sin(0.3 * row + 0.2 * col));
      },
      &d);
  return d;
}

TEST(FitExposureModel, ABusThatStopsAheadDoesNotSetTheStandstillsExposure) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const Drive d = MakeStop(seed);
    const ExposureModel m = FitExposureModel(d.observations, kViews, kRows * kCols);
    EXPECT_LT(MaxGainError(m, d), 0.01) << "seed " << seed;
  }
}

// Auto-exposure can step (a tunnel, a low sun): the fit must follow a step
// of 0.3 log units between two views, whatever it assumes between them.
TEST(FitExposureModel, FollowsAStepInExposure) {
  for (uint32_t seed : {1u, 2u}) {
    Drive d = MakeDrive(seed, false);
    for (auto& o : d.observations) {
      if (o.view < 30) continue;
      for (int c = 0; c < 3; ++c) o.bgr[c] = std::min(255.f, o.bgr[c] * std::exp(0.3f));
    }
    for (int k = 30; k < kViews; ++k) d.log_gain[k] += cv::Vec3d::all(0.3);
    const ExposureModel m = FitExposureModel(d.observations, kViews, kRows * kCols);
    EXPECT_LT(MaxGainError(m, d), 0.015) << "seed " << seed;
  }
}

TEST(FitExposureModel, LabelFrameIsTheReferenceAndUnseenViewsKeepThePrevious) {
  Drive d = MakeDrive(4, false);
  std::vector<ExposureObservation> kept;
  for (const auto& o : d.observations)
    if (o.view != 7) kept.push_back(o);
  const ExposureModel m = FitExposureModel(kept, kViews, kRows * kCols);
  EXPECT_EQ(m.log_gain[0], cv::Vec3d(0, 0, 0));
  EXPECT_EQ(m.log_gain[7], m.log_gain[6]);
}

}  // namespace exposure_fit_test
}  // namespace bipm
