#include "bev/exposure_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace bipm {

cv::Vec3f ExposureModel::Correction(int view, float r2) const {
  const double v = LogVignetting(r2);
  const cv::Vec3d& e = log_gain[view];
  return cv::Vec3f(static_cast<float>(std::exp(-e[0] - v)), static_cast<float>(std::exp(-e[1] - v)),
                   static_cast<float>(std::exp(-e[2] - v)));
}

namespace {

struct Obs {
  int32_t view, cell;
  float r2, range;
  double y[3];
  double w[3];
};

// Usable observations of cells seen by at least two views, in log units.
std::vector<Obs> Prepare(const std::vector<ExposureObservation>& observations, int cells,
                         const ExposureFitOptions& options) {
  auto usable = [&](const ExposureObservation& o) {
    for (int k = 0; k < 3; ++k)
      if (!(o.bgr[k] >= options.min_level && o.bgr[k] <= options.max_level)) return false;
    return true;
  };
  std::vector<int> seen(cells, 0);
  for (const auto& o : observations)
    if (usable(o)) ++seen[o.cell];
  std::vector<Obs> out;
  for (const auto& o : observations) {
    if (!usable(o) || seen[o.cell] < 2) continue;
    Obs p{o.view, o.cell, o.r2, o.range, {}, {1, 1, 1}};
    for (int k = 0; k < 3; ++k) p.y[k] = std::log(static_cast<double>(o.bgr[k]));
    out.push_back(p);
  }
  return out;
}

}  // namespace

ExposureModel FitExposureModel(const std::vector<ExposureObservation>& observations, int views,
                               int cells, const ExposureFitOptions& options) {
  ExposureModel model;
  model.log_gain.assign(views, cv::Vec3d(0, 0, 0));
  std::vector<Obs> obs = Prepare(observations, cells, options);
  model.observations_used = static_cast<int>(obs.size());
  if (obs.empty()) return model;
  std::vector<cv::Vec3d> radiance(cells, cv::Vec3d(0, 0, 0));
  std::vector<cv::Vec3d> sum(std::max(cells, views)), weight(std::max(cells, views));
  std::vector<uint8_t> view_seen(views, 0);
  for (const Obs& o : obs) view_seen[o.view] = 1;
  auto shared = [&](const Obs& o, int k) {
    return model.LogVignetting(o.r2) + model.beta[k] * o.range;
  };
  // Averages y minus the other terms per group (cell or view) into *out.
  auto average = [&](auto group_of, auto others, std::vector<cv::Vec3d>* out, int groups) {
    std::fill(sum.begin(), sum.begin() + groups, cv::Vec3d(0, 0, 0));
    std::fill(weight.begin(), weight.begin() + groups, cv::Vec3d(0, 0, 0));
    for (const Obs& o : obs) {
      const int g = group_of(o);
      for (int k = 0; k < 3; ++k) {
        sum[g][k] += o.w[k] * (o.y[k] - others(o, k));
        weight[g][k] += o.w[k];
      }
    }
    for (int g = 0; g < groups; ++g)
      for (int k = 0; k < 3; ++k)
        if (weight[g][k] > 0) (*out)[g][k] = sum[g][k] / weight[g][k];
  };
  for (int it = 0; it < options.iterations; ++it) {
    average([](const Obs& o) { return o.cell; },
            [&](const Obs& o, int k) { return model.log_gain[o.view][k] + shared(o, k); },
            &radiance, cells);
    average([](const Obs& o) { return o.view; },
            [&](const Obs& o, int k) { return radiance[o.cell][k] + shared(o, k); },
            &model.log_gain, views);
    // Gauge: the label frame is the reference (its gain is 1).
    const cv::Vec3d e0 = model.log_gain[0];
    for (auto& e : model.log_gain) e -= e0;
    for (auto& l : radiance) l += e0;
    if (options.fit_vignetting || options.fit_haze) {
      Eigen::Matrix<double, 5, 5> ata = Eigen::Matrix<double, 5, 5>::Zero();
      Eigen::Matrix<double, 5, 1> atb = Eigen::Matrix<double, 5, 1>::Zero();
      for (const Obs& o : obs) {
        for (int k = 0; k < 3; ++k) {
          Eigen::Matrix<double, 5, 1> a = Eigen::Matrix<double, 5, 1>::Zero();
          if (options.fit_vignetting) {
            a(0) = o.r2;
            a(1) = static_cast<double>(o.r2) * o.r2;
          }
          if (options.fit_haze) a(2 + k) = o.range;
          const double z = o.y[k] - radiance[o.cell][k] - model.log_gain[o.view][k];
          ata += o.w[k] * a * a.transpose();
          atb += o.w[k] * z * a;
        }
      }
      // A tiny ridge keeps the unknowns that are switched off at zero.
      ata += 1e-9 * (ata.trace() + 1.0) * Eigen::Matrix<double, 5, 5>::Identity();
      const Eigen::Matrix<double, 5, 1> theta = ata.ldlt().solve(atb);
      model.b1 = theta(0);
      model.b2 = theta(1);
      for (int k = 0; k < 3; ++k) model.beta[k] = theta(2 + k);
    }
    // Huber weights for the next round.
    for (Obs& o : obs) {
      for (int k = 0; k < 3; ++k) {
        const double r =
            std::abs(o.y[k] - radiance[o.cell][k] - model.log_gain[o.view][k] - shared(o, k));
        o.w[k] = r <= options.huber ? 1.0 : options.huber / r;
      }
    }
  }
  // Views without a usable observation keep the previous view's exposure.
  for (int v = 1; v < views; ++v)
    if (!view_seen[v]) model.log_gain[v] = model.log_gain[v - 1];
  std::vector<uint8_t> cell_used(cells, 0);
  for (const Obs& o : obs) cell_used[o.cell] = 1;
  model.cells_used = static_cast<int>(std::count(cell_used.begin(), cell_used.end(), 1));
  return model;
}

}  // namespace bipm
