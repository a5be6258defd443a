#include "bev/label_builder.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include "bev/exposure_fit.h"
#include "bev/homography.h"
#include "core/error.h"

namespace bipm {
namespace {

// About this many lattice cells (half of them in view, typically): enough
// for a stable median of log ratios.
constexpr double kLatticeCells = 2000.0;

struct ViewMap {
  Eigen::Matrix3d image_from_bev;
  bool above = false;
  const RawPyramid* pyramid = nullptr;
  int frame_offset = 0;
  double time_offset = 0.0;
  Pose image_from_road = Pose::Identity();  // camera j's optical frame from road frame i
  cv::Vec3f gain{1.f, 1.f, 1.f};
};

// Raw positions of three consecutive grid rows of one view, computed only at
// the columns asked for (callers read only those).
class RowWindow {
 public:
  RowWindow(const BevMapper& mapper, const ViewMap& view, int cols)
      : mapper_(mapper), view_(view), cols_(cols) {
    for (Slot& s : slots_) {
      s.x.assign(cols, 0.f);
      s.y.assign(cols, 0.f);
      s.done.assign(cols, 0);
    }
  }
  // Slots are r mod 3, so rows r-1, r and r+1 can be held at once.
  const float* X(int r) const { return slots_[r % 3].x.data(); }
  const float* Y(int r) const { return slots_[r % 3].y.data(); }
  // Row r computed at least at columns [c0, c1).
  void Ensure(int r, int c0, int c1, int64_t* mapped) {
    c0 = std::max(c0, 0);
    c1 = std::min(c1, cols_);
    if (c0 >= c1) return;
    Slot& s = slots_[r % 3];
    if (s.row != r) {
      std::fill(s.done.begin(), s.done.end(), 0);
      s.row = r;
    }
    int c = c0;
    while (c < c1) {
      if (s.done[c]) {
        ++c;
        continue;
      }
      int end = c + 1;
      while (end < c1 && !s.done[end]) ++end;
      mapper_.MapRow(view_.image_from_bev, view_.above, r, c, end, s.x.data(), s.y.data(), nullptr);
      std::fill(s.done.begin() + c, s.done.begin() + end, 1);
      *mapped += end - c;
      c = end;
    }
  }

 private:
  struct Slot {
    int row = -1;
    std::vector<float> x, y;
    std::vector<uint8_t> done;  // column computed for `row`
  };
  const BevMapper& mapper_;
  const ViewMap& view_;
  int cols_;
  Slot slots_[3];
};

// A kept sample before it is read: where and how to sample which view.
struct Choice {
  float density;
  int32_t bin;
  uint16_t view;
  float x, y;
  cv::Vec4f footprint;
  cv::Vec4f vote_footprint;  // StitchOptions::vote_scale > 1 only
};

// The stages of one BuildLabel call over shared state: the candidates' maps,
// their gains and the fitted vignetting.
class LabelBuild {
 public:
  LabelBuild(const BevMapper& mapper, const StitchOptions& options)
      : mapper_(mapper),
        options_(options),
        rows_(mapper.grid().rows()),
        cols_(mapper.grid().cols()),
        vcx_(static_cast<float>(mapper.camera().K()(0, 2))),
        vcy_(static_cast<float>(mapper.camera().K()(1, 2))) {
    const float half_w = 0.5f * mapper.camera().width(), half_h = 0.5f * mapper.camera().height();
    inv_half_diag2_ = 1.f / (half_w * half_w + half_h * half_h);
  }

  void MapViews(const std::vector<LabelCandidate>& candidates);
  // Exposure gains on the lattice: the joint photometric fit
  // (exposure_fit.h), or LabelStitcher's pairwise median rule.
  void FitGains(LabelBuildStats* stats);
  StitchResult Fuse(LabelBuildStats* stats);

 private:
  bool Usable(float d) const { return d > 0.0f && !(d < min_density()); }
  float min_density() const { return static_cast<float>(options_.min_density); }
  // The sample of view v at raw (x, y) with its exposure and the fitted
  // vignetting undone.
  cv::Vec3f Corrected(const ViewMap& v, float x, float y, const float acc[3]) const {
    float f = 1.f;
    if (vignetting_b1_ != 0.0 || vignetting_b2_ != 0.0) {
      const double r2 = VignettingRadius2(x, y, vcx_, vcy_, inv_half_diag2_);
      f = static_cast<float>(std::exp(-(vignetting_b1_ * r2 + vignetting_b2_ * r2 * r2)));
    }
    return cv::Vec3f(acc[0] * v.gain[0] * f, acc[1] * v.gain[1] * f, acc[2] * v.gain[2] * f);
  }
  // Lattice row k of view view_index: its observations for the joint fit and
  // its cells of the lattice view lv (the pairwise rule's input).
  // Scratch positions (row r, the row a stride away, one more): NaN except
  // while a cell is being mapped; one set per TBB range, not per row.
  struct LatticeScratch {
    explicit LatticeScratch(int cols)
        : xr(cols, kNan),
          yr(cols, kNan),
          xo(cols, kNan),
          yo(cols, kNan),
          xs(cols, kNan),
          ys(cols, kNan) {}
    static constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
    std::vector<float> xr, yr, xo, yo, xs, ys;
  };
  void LatticeRow(size_t view_index, const PyramidSampler& sampler, int k, int stride,
                  LatticeScratch* scratch, BevView* lv,
                  std::vector<ExposureObservation>* observations, int64_t* mapped,
                  int64_t* sampled) const;
  template <typename Wanted, typename Take>
  void VisitCells(const ViewMap& v, bool vote, Wanted wanted, Take take);
  // Vote samples: only robust and fused vote.
  bool Voting() const {
    return options_.vote_scale > 1.0 &&
           (options_.policy == FusionPolicy::kRobust || options_.policy == FusionPolicy::kFused);
  }
  void FuseLatest(LabelStitcher* stitcher);
  void FuseRanked(LabelStitcher* stitcher);

  const BevMapper& mapper_;
  const StitchOptions& options_;
  const int rows_, cols_;
  const float vcx_, vcy_;  // vignetting centre (exposure_fit.h)
  float inv_half_diag2_ = 0.f;
  double vignetting_b1_ = 0.0, vignetting_b2_ = 0.0;
  int stride_ = 0;  // exposure lattice step, 0 = no compensation
  std::vector<ViewMap> views_;
  std::atomic<int64_t> mapped_total_{0}, samples_total_{0};
};

void LabelBuild::MapViews(const std::vector<LabelCandidate>& candidates) {
  for (const LabelCandidate& c : candidates) {
    BIPM_CHECK(views_.empty() || c.frame_offset > views_.back().frame_offset,
               "BuildLabel: candidates must come in increasing frame offset");
    if (c.pyramid == nullptr) continue;
    BIPM_CHECK(c.pyramid->width() == mapper_.camera().width() &&
                   c.pyramid->height() == mapper_.camera().height(),
               "BuildLabel: frame is ", c.pyramid->width(), "x", c.pyramid->height(),
               " but the camera model is ", mapper_.camera().width(), "x",
               mapper_.camera().height());
    ViewMap v;
    v.image_from_bev = ImageJFromBevI(mapper_.camera(), mapper_.vehicle_from_camera(),
                                      mapper_.plane(), mapper_.grid(), c.vehicle_j_from_vehicle_i);
    v.above = CameraAbovePlane(mapper_.vehicle_from_camera(), mapper_.plane(),
                               c.vehicle_j_from_vehicle_i);
    v.image_from_road = ImageJFromRoadI(mapper_.camera(), mapper_.vehicle_from_camera(),
                                        mapper_.plane(), c.vehicle_j_from_vehicle_i);
    v.pyramid = c.pyramid;
    v.frame_offset = c.frame_offset;
    v.time_offset = c.time_offset;
    views_.push_back(v);
  }
  BIPM_CHECK(views_.size() < kNoProvenance, "BuildLabel: too many candidates");
}

void LabelBuild::LatticeRow(size_t view_index, const PyramidSampler& sampler, int k, int stride,
                            LatticeScratch* scratch, BevView* lv,
                            std::vector<ExposureObservation>* observations, int64_t* mapped,
                            int64_t* sampled) const {
  const ViewMap& v = views_[view_index];
  const int lattice_cols = cols_ / stride;
  const int offset = stride / 2;
  // Each lattice sample averages the stride x stride cells around it: the
  // neighbours FinishCell differences are placed a stride away, so the
  // footprint (and the mip level) covers the lattice cell. Local means
  // compare far better across views than single cells, whose texture and
  // blur differ from view to view.
  const float nan = LatticeScratch::kNan;
  std::vector<float>& xr = scratch->xr;
  std::vector<float>& yr = scratch->yr;
  std::vector<float>& xo = scratch->xo;
  std::vector<float>& yo = scratch->yo;
  std::vector<float>& xs = scratch->xs;
  std::vector<float>& ys = scratch->ys;
  const int r = k * stride + offset;
  int a = 0, b = 0;
  if (!mapper_.RowColumnRange(v.image_from_bev, v.above, r, &a, &b)) return;
  const bool down = r + stride < rows_;
  const int r_other = down ? r + stride : r - stride;
  if (r_other < 0) return;
  for (int m = 0; m < lattice_cols; ++m) {
    const int c = m * stride + offset;
    if (c < a || c >= b) continue;
    const bool right = c + stride < cols_;
    const int c_other = right ? c + stride : c - stride;
    const int slot = right ? c + 1 : c - 1;
    if (c_other < 0 || slot < 0 || slot >= cols_) continue;
    mapper_.MapRow(v.image_from_bev, v.above, r, c, c + 1, xr.data(), yr.data(), nullptr);
    mapper_.MapRow(v.image_from_bev, v.above, r, c_other, c_other + 1, xs.data(), ys.data(),
                   nullptr);
    mapper_.MapRow(v.image_from_bev, v.above, r_other, c, c + 1, xo.data(), yo.data(), nullptr);
    *mapped += 3;
    xr[slot] = xs[c_other];
    yr[slot] = ys[c_other];
    const float x = xr[c], y = yr[c];
    float density = 0.f;
    cv::Vec4f footprint;
    const CellStatus status =
        x == x ? mapper_.FinishCell(xr.data(), yr.data(), down ? nullptr : xo.data(),
                                    down ? nullptr : yo.data(), down ? xo.data() : nullptr,
                                    down ? yo.data() : nullptr, c, &density, &footprint)
               : CellStatus::kOutsideLens;
    xr[c] = yr[c] = xr[slot] = yr[slot] = nan;
    xs[c_other] = ys[c_other] = xo[c] = yo[c] = nan;
    if (status != CellStatus::kValid) continue;
    float acc[3] = {0.f, 0.f, 0.f};
    sampler.Sample(x, y, footprint, acc);
    ++*sampled;
    lv->bgr.at<cv::Vec3f>(k, m) = cv::Vec3f(acc[0], acc[1], acc[2]);
    // Only footprints wholly inside the image and off the ego mask: clamped
    // or bonnet taps would bias the fit.
    const float reach =
        0.5f * (footprint[3] - 1.f) * std::max(std::abs(footprint[1]), std::abs(footprint[2])) +
        std::exp2(footprint[0]);
    if (!(mapper_.RawPointVisible(x - reach, y - reach) &&
          mapper_.RawPointVisible(x + reach, y - reach) &&
          mapper_.RawPointVisible(x - reach, y + reach) &&
          mapper_.RawPointVisible(x + reach, y + reach))) {
      continue;
    }
    ExposureObservation o;
    o.view = static_cast<int32_t>(view_index);
    o.cell = k * lattice_cols + m;
    o.bgr = cv::Vec3f(acc[0], acc[1], acc[2]);
    o.r2 = VignettingRadius2(x, y, vcx_, vcy_, inv_half_diag2_);
    const Eigen::Vector2d p = mapper_.grid().CellCenter(r, c);
    o.range = static_cast<float>((v.image_from_road * Eigen::Vector3d(p.x(), p.y(), 0.0)).norm());
    observations->push_back(o);
    lv->valid.at<uint8_t>(k, m) = 255;
    // Differences over a stride: undo the stride in the density.
    lv->density.at<float>(k, m) = density / static_cast<float>(stride);
  }
}

void LabelBuild::FitGains(LabelBuildStats* stats) {
  if (!options_.exposure_compensation || views_.size() <= 1) return;
  const int stride = stride_ = GainLatticeStride(rows_, cols_);
  const int lattice_rows = rows_ / stride, lattice_cols = cols_ / stride;
  StitchOptions lattice_options = options_;
  lattice_options.min_overlap_cells =
      std::max(10, (options_.min_overlap_cells + stride * stride - 1) / (stride * stride));
  LabelStitcher lattice(lattice_rows, lattice_cols, lattice_options);
  std::vector<ExposureObservation> observations;
  for (size_t view_index = 0; view_index < views_.size(); ++view_index) {
    const ViewMap& v = views_[view_index];
    std::vector<std::vector<ExposureObservation>> row_observations(lattice_rows);
    BevView lv;
    lv.frame_offset = v.frame_offset;
    lv.time_offset = v.time_offset;
    lv.bgr = cv::Mat(lattice_rows, lattice_cols, CV_32FC3, cv::Scalar::all(0));
    lv.valid = cv::Mat(lattice_rows, lattice_cols, CV_8UC1, cv::Scalar::all(0));
    lv.density = cv::Mat(lattice_rows, lattice_cols, CV_32FC1, cv::Scalar::all(0));
    const PyramidSampler sampler(*v.pyramid);
    tbb::parallel_for(tbb::blocked_range<int>(0, lattice_rows, 4),
                      [&](const tbb::blocked_range<int>& range) {
                        int64_t mapped = 0, sampled = 0;
                        LatticeScratch scratch(cols_);
                        for (int k = range.begin(); k < range.end(); ++k) {
                          LatticeRow(view_index, sampler, k, stride, &scratch, &lv,
                                     &row_observations[k], &mapped, &sampled);
                        }
                        mapped_total_ += mapped;
                        samples_total_ += sampled;
                      });
    if (options_.photometric_fit) {
      for (const auto& row : row_observations)
        observations.insert(observations.end(), row.begin(), row.end());
    } else {
      lattice.Add(lv);
    }
  }
  if (options_.photometric_fit) {
    const ExposureModel model = FitExposureModel(observations, static_cast<int>(views_.size()),
                                                 lattice_rows * lattice_cols);
    vignetting_b1_ = model.b1;
    vignetting_b2_ = model.b2;
    const double max_log = std::log(options_.max_gain);
    for (size_t i = 0; i < views_.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        views_[i].gain[k] =
            static_cast<float>(std::exp(-std::clamp(model.log_gain[i][k], -max_log, max_log)));
      }
    }
    if (stats) stats->exposure = model;
  } else {
    const auto& gains = lattice.channel_gains();
    for (size_t i = 0; i < views_.size(); ++i) {
      views_[i].gain = cv::Vec3f(static_cast<float>(gains[i][0]), static_cast<float>(gains[i][1]),
                                 static_cast<float>(gains[i][2]));
    }
  }
}

// Visits the cells of view v that `wanted` accepts, row by row, with their
// footprints (and vote footprints when `vote`); `take` gets the usable ones.
// Rows run in parallel.
template <typename Wanted, typename Take>
void LabelBuild::VisitCells(const ViewMap& v, bool vote, Wanted wanted, Take take) {
  const float vote_scale = static_cast<float>(options_.vote_scale);
  tbb::parallel_for(
      tbb::blocked_range<int>(0, rows_, 8), [&](const tbb::blocked_range<int>& range) {
        RowWindow window(mapper_, v, cols_);
        int64_t mapped = 0;
        for (int r = range.begin(); r < range.end(); ++r) {
          int a = 0, b = 0;
          if (!mapper_.RowColumnRange(v.image_from_bev, v.above, r, &a, &b)) continue;
          // Runs of wanted cells: mapping a run's hull would map every cell
          // between scattered leftovers (corners no view sees) again and again.
          for (int lo = a; lo < b;) {
            if (!wanted(r, lo)) {
              ++lo;
              continue;
            }
            int hi = lo + 1;
            while (hi < b && wanted(r, hi)) ++hi;
            window.Ensure(r, lo - 1, hi + 1, &mapped);
            if (r > 0) window.Ensure(r - 1, lo, hi, &mapped);
            if (r + 1 < rows_) window.Ensure(r + 1, lo, hi, &mapped);
            const float* px = window.X(r);
            const float* py = window.Y(r);
            const float* px_up = r > 0 ? window.X(r - 1) : nullptr;
            const float* py_up = r > 0 ? window.Y(r - 1) : nullptr;
            const float* px_down = r + 1 < rows_ ? window.X(r + 1) : nullptr;
            const float* py_down = r + 1 < rows_ ? window.Y(r + 1) : nullptr;
            for (int c = lo; c < hi; ++c) {
              if (!(px[c] == px[c])) continue;
              float density;
              cv::Vec4f footprint, vote_footprint;
              if (mapper_.FinishCell(px, py, px_up, py_up, px_down, py_down, c, &density,
                                     &footprint, vote_scale,
                                     vote ? &vote_footprint : nullptr) != CellStatus::kValid ||
                  !Usable(density)) {
                continue;
              }
              take(r, c, px[c], py[c], density, footprint, vote_footprint);
            }
            lo = hi;
          }
        }
        mapped_total_ += mapped;
      });
}

// From the last view back: a cell's first usable view is its latest.
void LabelBuild::FuseLatest(LabelStitcher* stitcher) {
  std::vector<uint8_t> decided(static_cast<size_t>(rows_) * cols_, 0);
  for (size_t i = views_.size(); i-- > 0;) {
    const ViewMap& v = views_[i];
    const PyramidSampler sampler(*v.pyramid);
    VisitCells(
        v, false, [&](int r, int c) { return decided[static_cast<size_t>(r) * cols_ + c] == 0; },
        [&](int r, int c, float x, float y, float density, const cv::Vec4f& footprint,
            const cv::Vec4f&) {
          float acc[3] = {0.f, 0.f, 0.f};
          sampler.Sample(x, y, footprint, acc);
          stitcher->InsertSample(r, c, Corrected(v, x, y, acc), density, v.frame_offset,
                                 v.time_offset);
          decided[static_cast<size_t>(r) * cols_ + c] = 1;
        });
  }
  // One sample per decided cell: counted once here, not by an atomic add per
  // sample (a contended cache line at two threads).
  samples_total_ += std::count(decided.begin(), decided.end(), uint8_t{1});
}

// Rank every visible cell's densities; sample only the kept ones.
void LabelBuild::FuseRanked(LabelStitcher* stitcher) {
  const int slots = stitcher->slots();
  const int extra = stitcher->fusion_slots();
  const int stride = slots + extra;
  std::vector<Choice> kept(static_cast<size_t>(rows_) * cols_ * stride);
  std::vector<uint8_t> counts(static_cast<size_t>(rows_) * cols_, 0);
  std::vector<uint8_t> extra_counts(extra > 0 ? counts.size() : 0, 0);
  for (size_t i = 0; i < views_.size(); ++i) {
    const ViewMap& v = views_[i];
    const int32_t bin = stitcher->TimeBin(v.frame_offset, v.time_offset);
    VisitCells(
        v, Voting(), [](int, int) { return true; },
        [&](int r, int c, float x, float y, float density, const cv::Vec4f& footprint,
            const cv::Vec4f& vote_footprint) {
          const size_t index = static_cast<size_t>(r) * cols_ + c;
          const Choice choice{density,   bin,           static_cast<uint16_t>(i), x, y,
                              footprint, vote_footprint};
          stitch_detail::InsertRanked(options_.policy, slots, &kept[index * stride], &counts[index],
                                      choice);
          if (extra == 0) return;
          Choice any = choice;
          any.bin = static_cast<int32_t>(i);  // one bin per frame, as LabelStitcher's
          stitch_detail::InsertRanked(FusionPolicy::kFused, extra, &kept[index * stride + slots],
                                      &extra_counts[index], any);
        });
  }
  std::vector<PyramidSampler> samplers;
  samplers.reserve(views_.size());
  for (const ViewMap& v : views_) samplers.emplace_back(*v.pyramid);
  tbb::parallel_for(
      tbb::blocked_range<int>(0, rows_, 8), [&](const tbb::blocked_range<int>& range) {
        int64_t sampled = 0;
        Choice cell[32];
        for (int r = range.begin(); r < range.end(); ++r) {
          for (int c = 0; c < cols_; ++c) {
            const size_t index = static_cast<size_t>(r) * cols_ + c;
            const int count = counts[index];
            if (count == 0) continue;
            std::copy(&kept[index * stride], &kept[index * stride] + count, cell);
            int n = count;
            if (extra > 0) {
              std::copy(&kept[index * stride + slots],
                        &kept[index * stride + slots] + extra_counts[index], cell + n);
              n += extra_counts[index];
            }
            // The reference inserts in view order; so do we (see InsertRanked).
            // A view kept by both rankings is inserted once.
            std::sort(cell, cell + n,
                      [](const Choice& a, const Choice& b) { return a.view < b.view; });
            n = static_cast<int>(
                std::unique(cell, cell + n,
                            [](const Choice& a, const Choice& b) { return a.view == b.view; }) -
                cell);
            for (int k = 0; k < n; ++k) {
              const ViewMap& v = views_[cell[k].view];
              const PyramidSampler& sampler = samplers[cell[k].view];
              float acc[3] = {0.f, 0.f, 0.f};
              sampler.Sample(cell[k].x, cell[k].y, cell[k].footprint, acc);
              ++sampled;
              const cv::Vec3f value = Corrected(v, cell[k].x, cell[k].y, acc);
              if (!Voting()) {
                stitcher->InsertSample(r, c, value, cell[k].density, v.frame_offset, v.time_offset);
                continue;
              }
              float vote_acc[3] = {0.f, 0.f, 0.f};
              sampler.Sample(cell[k].x, cell[k].y, cell[k].vote_footprint, vote_acc);
              ++sampled;
              const cv::Vec3f vote = Corrected(v, cell[k].x, cell[k].y, vote_acc);
              stitcher->InsertSample(r, c, value, cell[k].density, v.frame_offset, v.time_offset,
                                     &vote);
            }
          }
        }
        samples_total_ += sampled;
      });
}

StitchResult LabelBuild::Fuse(LabelBuildStats* stats) {
  LabelStitcher stitcher(rows_, cols_, options_);
  for (const ViewMap& v : views_) {
    const double g[3] = {v.gain[0], v.gain[1], v.gain[2]};
    stitcher.DeclareView(v.frame_offset, g);
  }
  if (options_.policy == FusionPolicy::kLatest) {
    FuseLatest(&stitcher);
  } else {
    FuseRanked(&stitcher);
  }
  if (stats) {
    stats->cells_mapped = mapped_total_.load();
    stats->samples = samples_total_.load();
    stats->lattice_stride = stride_;
  }
  return stitcher.Finish();
}

}  // namespace

int GainLatticeStride(int rows, int cols) {
  const double cells = static_cast<double>(rows) * cols;
  int stride = static_cast<int>(std::floor(std::sqrt(cells / kLatticeCells)));
  return std::clamp(stride, 1, std::max(1, std::min({rows, cols, 16})));
}

StitchResult BuildLabel(const BevMapper& mapper, const std::vector<LabelCandidate>& candidates,
                        const StitchOptions& options, LabelBuildStats* stats) {
  options.Validate();
  LabelBuild build(mapper, options);
  build.MapViews(candidates);
  build.FitGains(stats);
  return build.Fuse(stats);
}

}  // namespace bipm
