#include "bev/exposure_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/order_statistic.h"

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
  double y[3];  // log sample
  double w[3];  // robust weight
  double r[3];  // residual of the current model
};

// Usable observations of cells seen by at least two views, in log units,
// grouped by cell (stable: the input order within a cell is kept).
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
    Obs p{o.view, o.cell, o.r2, o.range, {}, {1, 1, 1}, {0, 0, 0}};
    for (int k = 0; k < 3; ++k) p.y[k] = std::log(static_cast<double>(o.bgr[k]));
    out.push_back(p);
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Obs& a, const Obs& b) { return a.cell < b.cell; });
  return out;
}

// Calls f(begin, end) for each cell's run of observations (they are grouped
// by cell).
template <typename F>
void ForEachCell(const std::vector<Obs>& obs, F f) {
  for (size_t begin = 0; begin < obs.size();) {
    size_t end = begin;
    while (end < obs.size() && obs[end].cell == obs[begin].cell) ++end;
    f(begin, end);
    begin = end;
  }
}

// The unknowns once the cell radiances are eliminated: e_{v,k} for views
// 1.., then b1, b2 (shared by the channels), then beta_k.
struct Layout {
  int views;
  bool vignetting, haze;
  int Gain(int view, int k) const { return view == 0 ? -1 : 3 * (view - 1) + k; }
  int B1() const { return vignetting ? 3 * (views - 1) : -1; }
  int B2() const { return vignetting ? 3 * (views - 1) + 1 : -1; }
  int Beta(int k) const { return haze ? 3 * (views - 1) + (vignetting ? 2 : 0) + k : -1; }
  int Size() const { return 3 * (views - 1) + (vignetting ? 2 : 0) + (haze ? 3 : 0); }
};

// out[i] -= (u[i] * ub) / weight for i < n, in Eigen's SIMD packets. The
// division stays a division (IEEE: the same bits in every lane), so the
// result is exactly the scalar loop's, faster.
void SubtractScaledRun(const double* u, double ub, double weight, int n, double* out) {
  Eigen::Map<Eigen::ArrayXd>(out, n) -= Eigen::Map<const Eigen::ArrayXd>(u, n) * ub / weight;
}

// One channel's unknowns, numbered contiguously: the gains of views 1..
// (0..views-2), then b1, b2 and beta_k. A cell's views are mostly a run of
// consecutive frames, so its downdate runs over contiguous memory. The
// entries among b1 and b2 are shared by the channels and summed in one
// place (shared_), in the order the cells and channels come.
class ChannelNormal {
 public:
  ChannelNormal(const Layout& layout, int k) : layout_(layout), k_(k), gains_(layout.views - 1) {
    size_ = gains_ + (layout.vignetting ? 2 : 0) + (layout.haze ? 1 : 0);
    normal_ = Eigen::MatrixXd::Zero(size_, size_);
    u_ = Eigen::VectorXd::Zero(size_);
  }
  // Adds observation o of this channel (weight w, log sample y): its design
  // row (gain 1, b1 r2, b2 r2^2, beta range, where present) times itself and
  // w to the normal matrix, times w y to rhs and times w to u. Written out
  // for the row's fixed pattern; every entry gets the product and the order
  // of the generic outer product (row entries ascending).
  void Accumulate(const Obs& o, double w, double y, Eigen::VectorXd* rhs, Eigen::Matrix2d* shared,
                  std::vector<int>* touched) {
    const int g = o.view - 1;  // -1: the reference view has no gain
    const double r2 = o.r2, r4 = static_cast<double>(o.r2) * o.r2, d = o.range;
    if (g >= 0) {
      normal_(g, g) += w;
      (*rhs)(3 * g + k_) += w * y;
      if (u_(g) == 0.0) touched->push_back(g);
      u_(g) += w;
    }
    if (layout_.vignetting) {
      const double w1 = w * r2, w2 = w * r4;
      if (g >= 0) {
        normal_(gains_, g) += w1;
        normal_(gains_ + 1, g) += w2;
      }
      (*shared)(0, 0) += w1 * r2;
      (*shared)(1, 0) += w2 * r2;
      (*shared)(1, 1) += w2 * r4;
      (*rhs)(layout_.B1()) += w1 * y;
      (*rhs)(layout_.B2()) += w2 * y;
      u_(gains_) += w1;
      u_(gains_ + 1) += w2;
    }
    if (layout_.haze) {
      const int l = size_ - 1;
      const double wb = w * d;
      if (g >= 0) normal_(l, g) += wb;
      if (layout_.vignetting) {
        normal_(l, gains_) += wb * r2;
        normal_(l, gains_ + 1) += wb * r4;
      }
      normal_(l, l) += wb * d;
      (*rhs)(layout_.Beta(k_)) += wb * y;
      u_(l) += wb;
    }
  }
  int Global(int l) const {
    if (l < gains_) return 3 * l + k_;
    if (layout_.vignetting && l == gains_) return layout_.B1();
    if (layout_.vignetting && l == gains_ + 1) return layout_.B2();
    return layout_.Beta(k_);
  }
  bool Shared(int l) const { return layout_.vignetting && (l == gains_ || l == gains_ + 1); }
  void AppendShared(std::vector<int>* touched) const {
    for (int l = gains_; l < size_; ++l) touched->push_back(l);
  }
  // Entry (a, b), a >= b: the channel's own, or the shared one.
  double& At(int a, int b, Eigen::Matrix2d* shared) {
    if (Shared(a) && Shared(b)) return (*shared)(a - gains_, b - gains_);
    return normal_(a, b);
  }
  Eigen::VectorXd& u() { return u_; }
  // normal(a, b) -= u(a) u(b) / weight for a >= b in `touched` (sorted).
  // The runs of consecutive unknowns are found once per cell: run_end_[i]
  // is where the run holding touched[i] ends.
  void Downdate(const std::vector<int>& touched, double weight, Eigen::Matrix2d* shared) {
    const double* u = u_.data();
    const size_t m = touched.size();
    run_end_.resize(m);
    for (size_t i = m; i-- > 0;)
      run_end_[i] = i + 1 < m && touched[i + 1] == touched[i] + 1 ? run_end_[i + 1] : i + 1;
    for (size_t j = 0; j < m; ++j) {
      const int b = touched[j];
      if (Shared(b)) {
        for (size_t i = j; i < m; ++i) {
          const int a = touched[i];
          At(a, b, shared) -= u[a] * u[b] / weight;
        }
        continue;
      }
      double* column = normal_.col(b).data();
      for (size_t i = j; i < m; i = run_end_[i]) {
        SubtractScaledRun(u + touched[i], u[b], weight, static_cast<int>(run_end_[i] - i),
                          column + touched[i]);
      }
    }
  }
  // Copies the lower triangle into the whole problem's (shared entries aside).
  void AddTo(Eigen::MatrixXd* normal) const {
    for (int b = 0; b < size_; ++b)
      for (int a = b; a < size_; ++a)
        if (!(Shared(a) && Shared(b))) (*normal)(Global(a), Global(b)) = normal_(a, b);
  }

 private:
  const Layout& layout_;
  int k_, gains_, size_ = 0;
  Eigen::MatrixXd normal_;
  Eigen::VectorXd u_;
  std::vector<size_t> run_end_;
};

// Weighted least squares of the linear model for fixed weights, the cell
// radiances eliminated per cell (Schur complement): every unknown solved
// exactly at once, so the shared terms do not creep towards their values
// over many alternating rounds. Returns theta.
// With `anchor`, the exposures are held at anchor's values (a stiff
// prior); with hold_shared, vignetting and haze are held at zero.
// Only the lower triangle of the normal matrix is built (LDLT reads no
// other), per channel (ChannelNormal); every entry is summed in the order
// of a direct build.
Eigen::VectorXd SolveShared(const std::vector<Obs>& obs, const Layout& layout, double haze_prior,
                            const std::vector<cv::Vec3d>* anchor, bool hold_shared) {
  const int n = layout.Size();
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);
  std::vector<ChannelNormal> channels;
  for (int k = 0; k < 3; ++k) channels.emplace_back(layout, k);
  Eigen::Matrix2d shared = Eigen::Matrix2d::Zero();  // b1 and b2 (lower)
  std::vector<int> touched;
  ForEachCell(obs, [&](size_t begin, size_t end) {
    for (int k = 0; k < 3; ++k) {
      ChannelNormal& channel = channels[k];
      Eigen::VectorXd& u = channel.u();
      double weight = 0.0, wy = 0.0;
      touched.clear();
      for (size_t i = begin; i < end; ++i) {
        const Obs& o = obs[i];
        const double w = o.w[k];
        if (w <= 0.0) continue;
        channel.Accumulate(o, w, o.y[k], &rhs, &shared, &touched);
        weight += w;
        wy += w * o.y[k];
      }
      if (weight > 0.0) {
        // The views come in order: the gains are mostly sorted already.
        if (!std::is_sorted(touched.begin(), touched.end())) {
          std::sort(touched.begin(), touched.end());
        }
        channel.AppendShared(&touched);
        channel.Downdate(touched, weight, &shared);
        for (int b : touched) rhs(channel.Global(b)) -= u(b) * wy / weight;
      }
      for (int a : touched) u(a) = 0.0;
    }
  });
  Eigen::MatrixXd normal = Eigen::MatrixXd::Zero(n, n);
  for (const ChannelNormal& channel : channels) channel.AddTo(&normal);
  if (layout.vignetting) {
    normal(layout.B1(), layout.B1()) = shared(0, 0);
    normal(layout.B2(), layout.B1()) = shared(1, 0);
    normal(layout.B2(), layout.B2()) = shared(1, 1);
  }
  for (int k = 0; k < 3; ++k) {
    if (layout.Beta(k) >= 0) normal(layout.Beta(k), layout.Beta(k)) += haze_prior;
  }
  // A tiny ridge keeps unknowns without observations (unseen views) at zero.
  normal.diagonal().array() += 1e-9 * (normal.trace() / std::max(n, 1) + 1.0);
  const double stiff = 1e3 * (normal.trace() / std::max(n, 1) + 1.0);
  if (hold_shared) {
    for (int i = 3 * (layout.views - 1); i < n; ++i) normal(i, i) += stiff;
  }
  if (anchor) {
    for (int v = 1; v < layout.views; ++v) {
      for (int k = 0; k < 3; ++k) {
        normal(layout.Gain(v, k), layout.Gain(v, k)) += stiff;
        rhs(layout.Gain(v, k)) += stiff * (*anchor)[v][k];
      }
    }
  }
  return normal.ldlt().solve(rhs);  // LDLT<MatrixXd, Lower>: the lower triangle
}

// Sets the model from theta, then the cell radiances and the residuals.
void Apply(const Eigen::VectorXd& theta, const Layout& layout, std::vector<Obs>* obs,
           ExposureModel* model) {
  auto at = [&](int i) { return i >= 0 ? theta(i) : 0.0; };
  model->b1 = at(layout.B1());
  model->b2 = at(layout.B2());
  for (int v = 0; v < layout.views; ++v)
    for (int k = 0; k < 3; ++k) model->log_gain[v][k] = at(layout.Gain(v, k));
  for (int k = 0; k < 3; ++k) model->beta[k] = at(layout.Beta(k));
  ForEachCell(*obs, [&](size_t begin, size_t end) {
    for (int k = 0; k < 3; ++k) {
      double weight = 0.0, sum = 0.0;
      for (size_t i = begin; i < end; ++i) {
        Obs& o = (*obs)[i];
        o.r[k] = o.y[k] - model->log_gain[o.view][k] - model->LogVignetting(o.r2) -
                 model->beta[k] * o.range;
        weight += o.w[k];
        sum += o.w[k] * o.r[k];
      }
      const double radiance = weight > 0.0 ? sum / weight : 0.0;
      for (size_t i = begin; i < end; ++i) (*obs)[i].r[k] -= radiance;
    }
  });
}

// Tukey's biweight at tukey_sigmas robust standard deviations of the
// residuals (at least `floor`): a vehicle that hides the same part of many
// views gets no say at all, where Huber would still let every such cell
// pull by its threshold, all the same way.
void Reweight(double floor, const ExposureFitOptions& options, std::vector<Obs>* obs) {
  std::vector<double> a;
  a.reserve(obs->size() * 3);
  for (const Obs& o : *obs)
    for (int k = 0; k < 3; ++k) a.push_back(std::abs(o.r[k]));
  const double c = std::max(options.tukey_sigmas * 1.4826 * KthSmallest(&a, a.size() / 2), floor);
  for (Obs& o : *obs) {
    for (int k = 0; k < 3; ++k) {
      const double r = std::abs(o.r[k]) / c;
      const double t = r < 1.0 ? 1.0 - r * r : 0.0;
      o.w[k] = t * t;
    }
  }
}

// Mode of the values (log ratios): the centre of the densest 0.05-wide
// window, refined to the mean inside it. A vehicle that hides most of the
// cells two views share gives ratios spread by the road's texture; the
// cells both see as road agree to the noise.
double DensestMode(std::vector<double>* values) {
  std::sort(values->begin(), values->end());
  const std::vector<double>& v = *values;
  constexpr double kWidth = 0.05;
  size_t best = 0, best_count = 0;
  for (size_t i = 0, j = 0; i < v.size(); ++i) {
    while (j < v.size() && v[j] - v[i] <= kWidth) ++j;
    if (j - i > best_count) best = i, best_count = j - i;
  }
  double sum = 0.0;
  for (size_t i = best; i < best + best_count; ++i) sum += v[i];
  return best_count ? sum / static_cast<double>(best_count) : 0.0;
}

// Exposures as a chain of pairwise modes: each view against the earlier view
// (of the last 8) it shares most cells with. The start for the joint fit,
// so that the reweighting begins in the road's mode, not the occluder's.
std::vector<cv::Vec3d> ChainedModes(const std::vector<Obs>& obs, int views, int cells) {
  std::vector<cv::Vec3d> gain(views, cv::Vec3d(0, 0, 0));
  std::vector<std::vector<int>> at(views, std::vector<int>());  // cell -> observation
  for (size_t i = 0; i < obs.size(); ++i) {
    auto& row = at[obs[i].view];
    if (row.empty()) row.assign(cells, -1);
    row[obs[i].cell] = static_cast<int>(i);
  }
  std::vector<double> d;
  for (int v = 1; v < views; ++v) {
    gain[v] = gain[v - 1];
    if (at[v].empty()) continue;
    int ref = -1, shared_best = 0;
    for (int u = v - 1; u >= std::max(0, v - 8); --u) {
      if (at[u].empty()) continue;
      int shared = 0;
      for (int c = 0; c < cells; ++c) shared += at[v][c] >= 0 && at[u][c] >= 0;
      if (shared > shared_best) ref = u, shared_best = shared;
    }
    if (ref < 0 || shared_best < 30) continue;
    for (int k = 0; k < 3; ++k) {
      d.clear();
      for (int c = 0; c < cells; ++c)
        if (at[v][c] >= 0 && at[ref][c] >= 0)
          d.push_back(obs[at[v][c]].y[k] - obs[at[ref][c]].y[k]);
      gain[v][k] = gain[ref][k] + DensestMode(&d);
    }
  }
  return gain;
}

// Graduated: the exposures start at the chained modes and the shared terms
// at zero, and are held there while the first, wide Tukey weights set the
// occluded samples aside (else the shared terms and then the exposures bend
// to explain them); then the shared terms are freed (unless hold_shared),
// then the exposures, with weights at the residuals' own spread.
void FitRounds(const Layout& layout, const ExposureFitOptions& options,
               const std::vector<cv::Vec3d>& start, bool hold_shared, std::vector<Obs>* obs,
               ExposureModel* model) {
  for (int it = 0; it < options.iterations; ++it) {
    Apply(SolveShared(*obs, layout, options.haze_prior, it < 2 ? &start : nullptr,
                      hold_shared || it < 1),
          layout, obs, model);
    if (it + 1 < options.iterations)
      Reweight(it == 0 ? options.tukey_first_floor : options.tukey_floor, options, obs);
  }
}

// Whether the shared terms are ones a lens and the air can produce.
bool Plausible(const ExposureModel& model, const ExposureFitOptions& options) {
  const double corner = model.LogVignetting(1.0), half = model.LogVignetting(0.5);
  if (!(std::min(corner, half) >= -options.max_corner_vignetting)) return false;
  for (int k = 0; k < 3; ++k)
    if (!(std::abs(model.beta[k]) <= options.max_haze_slope)) return false;
  return true;
}

}  // namespace

ExposureModel FitExposureModel(const std::vector<ExposureObservation>& observations, int views,
                               int cells, const ExposureFitOptions& options) {
  ExposureModel model;
  model.log_gain.assign(views, cv::Vec3d(0, 0, 0));
  std::vector<Obs> obs = Prepare(observations, cells, options);
  model.observations_used = static_cast<int>(obs.size());
  if (obs.empty() || views < 1) return model;
  const Layout layout{views, options.fit_vignetting, options.fit_haze};
  const std::vector<cv::Vec3d> start = ChainedModes(obs, views, cells);
  FitRounds(layout, options, start, false, &obs, &model);
  if (!Plausible(model, options)) {
    for (Obs& o : obs) o.w[0] = o.w[1] = o.w[2] = 1.0;
    FitRounds(layout, options, start, true, &obs, &model);
    model.shared_held = true;
  }
  // Views without a usable observation keep the previous view's exposure.
  std::vector<uint8_t> view_seen(views, 0), cell_used(cells, 0);
  for (const Obs& o : obs) view_seen[o.view] = cell_used[o.cell] = 1;
  for (int v = 1; v < views; ++v)
    if (!view_seen[v]) model.log_gain[v] = model.log_gain[v - 1];
  model.cells_used = static_cast<int>(std::count(cell_used.begin(), cell_used.end(), 1));
  return model;
}

}  // namespace bipm
