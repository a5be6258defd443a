// Joint photometric fit of the views of one label: per-view exposure,
// lens vignetting and a haze slope, from road cells seen by several views.
//
// A road cell c seen by view k at raw pixel p and range d (metres) shows
//   log I_k(c) = log L(c) + e_k + b1 * r2(p) + b2 * r2(p)^2 + beta * d
// with L the cell's radiance, e_k the view's log exposure (per channel, e_0 =
// 0: the label frame is the reference), r2 the squared distance of p from
// the principal point in units of the half image diagonal (vignetting,
// shared by the channels) and beta the per-channel haze slope. Fitting only
// e_k (what pairwise median gains do) lets the systematic differences between
// consecutive views, which see each cell a little lower in the image and a
// little closer, leak into the gains: along a 60-frame window they compound
// to 10-20 % of brightness between the near and the far end of a label. The
// joint model explains them, so the gains come out unbiased; the fitted
// vignetting is also removed from every sample (the haze term only keeps it
// out of the gains: its correction depends on the unknown albedo).
//
// Linear in all unknowns. The exposures start from a chain of pairwise modes
// of the views' log ratios (robust to an occluder that fills most of what two
// views share, such as a bus stopped ahead), then rounds of an exact solve
// of all unknowns (cell radiances eliminated per cell) and Tukey reweighting,
// graduated: exposures and then the shared terms are held for the first
// rounds. Moving objects, glare and misregistration drop out. Serial,
// deterministic.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace bipm {

struct ExposureObservation {
  int32_t view = 0;
  int32_t cell = 0;
  cv::Vec3f bgr;      // sample value, 0..255
  float r2 = 0.f;     // squared normalised distance from the principal point
  float range = 0.f;  // metres from the camera to the road point
};

struct ExposureFitOptions {
  bool fit_vignetting = true;
  bool fit_haze = true;
  // Rounds of an exact weighted least-squares solve, then Tukey weights at
  // tukey_sigmas robust standard deviations of the residuals, no less than
  // tukey_floor (tukey_first_floor in the first round, before vignetting is
  // fitted).
  int iterations = 8;
  double tukey_sigmas = 4.685;
  double tukey_floor = 0.03;
  double tukey_first_floor = 0.15;
  // Pull of the haze slopes towards 0 (normal-equation units): on a straight
  // drive a slope is nearly a linear drift of the exposures, so without it
  // the split between the two is decided by noise.
  double haze_prior = 1e4;
  // The shared terms a lens and the air can produce: at most this much log
  // darkening at the image corners (r2 = 1) and this haze slope (1/m, per
  // channel). A fit beyond them has bent vignetting and haze into an
  // exposure drift around an occluder (a bus stopped ahead of a braking car
  // fitted 1.57 and 0.11/m, its exposures drifting 1.7 log units); it is
  // fitted again with those terms held at zero.
  double max_corner_vignetting = 1.0;
  double max_haze_slope = 0.01;
  // Samples outside [min_level, max_level] carry noise or no ratio information.
  float min_level = 8.f;
  float max_level = 247.f;
};

struct ExposureModel {
  std::vector<cv::Vec3d> log_gain;  // e_k per view and channel (e_0 = 0)
  double b1 = 0.0, b2 = 0.0;        // vignetting, log domain
  cv::Vec3d beta{0, 0, 0};          // haze slope per channel (1/m)
  bool shared_held = false;         // the shared terms were implausible, held at 0
  int cells_used = 0;               // cells seen by at least two views
  int observations_used = 0;
  // Factor that undoes view k's exposure (per channel) and the vignetting at
  // r2: multiply a sample by it.
  cv::Vec3f Correction(int view, float r2) const;
  double LogVignetting(double r2) const { return b1 * r2 + b2 * r2 * r2; }
};

// views: number of views (observations reference 0..views-1); cells: number
// of distinct cell ids. Views without usable observations keep e = the
// previous view's (or 0).
ExposureModel FitExposureModel(const std::vector<ExposureObservation>& observations, int views,
                               int cells, const ExposureFitOptions& options = ExposureFitOptions());

// r2 of raw pixel (x, y) for principal point (cx, cy) of a width x height image.
inline float VignettingRadius2(float x, float y, float cx, float cy, float inv_half_diag2) {
  const float dx = x - cx, dy = y - cy;
  return (dx * dx + dy * dy) * inv_half_diag2;
}

}  // namespace bipm
