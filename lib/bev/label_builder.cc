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
};

}  // namespace

int GainLatticeStride(int rows, int cols) {
  const double cells = static_cast<double>(rows) * cols;
  int stride = static_cast<int>(std::floor(std::sqrt(cells / kLatticeCells)));
  return std::clamp(stride, 1, std::max(1, std::min({rows, cols, 16})));
}

StitchResult BuildLabel(const BevMapper& mapper, const std::vector<LabelCandidate>& candidates,
                        const StitchOptions& options, LabelBuildStats* stats) {
  options.Validate();
  const BevGrid& grid = mapper.grid();
  const int rows = grid.rows(), cols = grid.cols();
  std::vector<ViewMap> views;
  for (const LabelCandidate& c : candidates) {
    BIPM_CHECK(views.empty() || c.frame_offset > views.back().frame_offset,
               "BuildLabel: candidates must come in increasing frame offset");
    if (c.pyramid == nullptr) continue;
    BIPM_CHECK(c.pyramid->width() == mapper.camera().width() &&
                   c.pyramid->height() == mapper.camera().height(),
               "BuildLabel: frame is ", c.pyramid->width(), "x", c.pyramid->height(),
               " but the camera model is ", mapper.camera().width(), "x", mapper.camera().height());
    ViewMap v;
    v.image_from_bev = ImageJFromBevI(mapper.camera(), mapper.vehicle_from_camera(), mapper.plane(),
                                      grid, c.vehicle_j_from_vehicle_i);
    v.above =
        CameraAbovePlane(mapper.vehicle_from_camera(), mapper.plane(), c.vehicle_j_from_vehicle_i);
    v.image_from_road = ImageJFromRoadI(mapper.camera(), mapper.vehicle_from_camera(),
                                        mapper.plane(), c.vehicle_j_from_vehicle_i);
    v.pyramid = c.pyramid;
    v.frame_offset = c.frame_offset;
    v.time_offset = c.time_offset;
    views.push_back(v);
  }
  BIPM_CHECK(views.size() < kNoProvenance, "BuildLabel: too many candidates");
  std::atomic<int64_t> mapped_total{0}, samples_total{0};
  const float min_density = static_cast<float>(options.min_density);
  auto usable = [&](float d) { return d > 0.0f && !(d < min_density); };

  // Vignetting radius of a raw position (exposure_fit.h).
  const float vcx = static_cast<float>(mapper.camera().K()(0, 2));
  const float vcy = static_cast<float>(mapper.camera().K()(1, 2));
  const float half_w = 0.5f * mapper.camera().width(), half_h = 0.5f * mapper.camera().height();
  const float inv_half_diag2 = 1.f / (half_w * half_w + half_h * half_h);
  double vignetting_b1 = 0.0, vignetting_b2 = 0.0;
  // The sample of view v at raw (x, y) with its exposure and the fitted
  // vignetting undone.
  auto corrected = [&](const ViewMap& v, float x, float y, const float acc[3]) {
    float f = 1.f;
    if (vignetting_b1 != 0.0 || vignetting_b2 != 0.0) {
      const double r2 = VignettingRadius2(x, y, vcx, vcy, inv_half_diag2);
      f = static_cast<float>(std::exp(-(vignetting_b1 * r2 + vignetting_b2 * r2 * r2)));
    }
    return cv::Vec3f(acc[0] * v.gain[0] * f, acc[1] * v.gain[1] * f, acc[2] * v.gain[2] * f);
  };

  // 1. Exposure gains on the lattice: the joint photometric fit
  // (exposure_fit.h), or LabelStitcher's pairwise median rule.
  int stride = 0;
  if (options.exposure_compensation && views.size() > 1) {
    stride = GainLatticeStride(rows, cols);
    const int lattice_rows = rows / stride, lattice_cols = cols / stride;
    const int offset = stride / 2;
    StitchOptions lattice_options = options;
    lattice_options.min_overlap_cells =
        std::max(10, (options.min_overlap_cells + stride * stride - 1) / (stride * stride));
    LabelStitcher lattice(lattice_rows, lattice_cols, lattice_options);
    std::vector<ExposureObservation> observations;
    for (size_t view_index = 0; view_index < views.size(); ++view_index) {
      const ViewMap& v = views[view_index];
      std::vector<std::vector<ExposureObservation>> row_observations(lattice_rows);
      BevView lv;
      lv.frame_offset = v.frame_offset;
      lv.time_offset = v.time_offset;
      lv.bgr = cv::Mat(lattice_rows, lattice_cols, CV_32FC3, cv::Scalar::all(0));
      lv.valid = cv::Mat(lattice_rows, lattice_cols, CV_8UC1, cv::Scalar::all(0));
      lv.density = cv::Mat(lattice_rows, lattice_cols, CV_32FC1, cv::Scalar::all(0));
      const PyramidSampler sampler(*v.pyramid);
      tbb::parallel_for(
          tbb::blocked_range<int>(0, lattice_rows, 4), [&](const tbb::blocked_range<int>& range) {
            // Each lattice sample averages the stride x stride cells around
            // it: the neighbours FinishCell differences are placed a stride
            // away, so the footprint (and the mip level) covers the lattice
            // cell. Local means compare far better across views than single
            // cells, whose texture and blur differ from view to view.
            const float nan = std::numeric_limits<float>::quiet_NaN();
            // Row r, the row a stride away, and scratch; NaN except while a
            // cell is being mapped.
            std::vector<float> xr(cols, nan), yr(cols, nan), xo(cols, nan), yo(cols, nan);
            std::vector<float> xs(cols, nan), ys(cols, nan);
            int64_t mapped = 0, sampled = 0;
            for (int k = range.begin(); k < range.end(); ++k) {
              const int r = k * stride + offset;
              int a = 0, b = 0;
              if (!mapper.RowColumnRange(v.image_from_bev, v.above, r, &a, &b)) continue;
              const bool down = r + stride < rows;
              const int r_other = down ? r + stride : r - stride;
              if (r_other < 0) continue;
              for (int m = 0; m < lattice_cols; ++m) {
                const int c = m * stride + offset;
                if (c < a || c >= b) continue;
                const bool right = c + stride < cols;
                const int c_other = right ? c + stride : c - stride;
                const int slot = right ? c + 1 : c - 1;
                if (c_other < 0 || slot < 0 || slot >= cols) continue;
                mapper.MapRow(v.image_from_bev, v.above, r, c, c + 1, xr.data(), yr.data(),
                              nullptr);
                mapper.MapRow(v.image_from_bev, v.above, r, c_other, c_other + 1, xs.data(),
                              ys.data(), nullptr);
                mapper.MapRow(v.image_from_bev, v.above, r_other, c, c + 1, xo.data(), yo.data(),
                              nullptr);
                mapped += 3;
                xr[slot] = xs[c_other];
                yr[slot] = ys[c_other];
                const float x = xr[c], y = yr[c];
                float density = 0.f;
                cv::Vec4f footprint;
                const CellStatus status =
                    x == x
                        ? mapper.FinishCell(xr.data(), yr.data(), down ? nullptr : xo.data(),
                                            down ? nullptr : yo.data(), down ? xo.data() : nullptr,
                                            down ? yo.data() : nullptr, c, &density, &footprint)
                        : CellStatus::kOutsideLens;
                xr[c] = yr[c] = xr[slot] = yr[slot] = nan;
                xs[c_other] = ys[c_other] = xo[c] = yo[c] = nan;
                if (status != CellStatus::kValid) continue;
                float acc[3] = {0.f, 0.f, 0.f};
                sampler.Sample(x, y, footprint, acc);
                ++sampled;
                lv.bgr.at<cv::Vec3f>(k, m) = cv::Vec3f(acc[0], acc[1], acc[2]);
                // Only footprints wholly inside the image and off the ego
                // mask: clamped or bonnet taps would bias the fit.
                const float reach = 0.5f * (footprint[3] - 1.f) *
                                        std::max(std::abs(footprint[1]), std::abs(footprint[2])) +
                                    std::exp2(footprint[0]);
                if (!(mapper.RawPointVisible(x - reach, y - reach) &&
                      mapper.RawPointVisible(x + reach, y - reach) &&
                      mapper.RawPointVisible(x - reach, y + reach) &&
                      mapper.RawPointVisible(x + reach, y + reach))) {
                  continue;
                }
                ExposureObservation o;
                o.view = static_cast<int32_t>(view_index);
                o.cell = k * lattice_cols + m;
                o.bgr = cv::Vec3f(acc[0], acc[1], acc[2]);
                o.r2 = VignettingRadius2(x, y, vcx, vcy, inv_half_diag2);
                const Eigen::Vector2d p = grid.CellCenter(r, c);
                o.range = static_cast<float>(
                    (v.image_from_road * Eigen::Vector3d(p.x(), p.y(), 0.0)).norm());
                row_observations[k].push_back(o);
                lv.valid.at<uint8_t>(k, m) = 255;
                // Differences over a stride: undo the stride in the density.
                lv.density.at<float>(k, m) = density / static_cast<float>(stride);
              }
            }
            mapped_total += mapped;
            samples_total += sampled;
          });
      if (options.photometric_fit) {
        for (const auto& row : row_observations)
          observations.insert(observations.end(), row.begin(), row.end());
      } else {
        lattice.Add(lv);
      }
    }
    if (options.photometric_fit) {
      const ExposureModel model = FitExposureModel(observations, static_cast<int>(views.size()),
                                                   lattice_rows * lattice_cols);
      vignetting_b1 = model.b1;
      vignetting_b2 = model.b2;
      const double max_log = std::log(options.max_gain);
      for (size_t i = 0; i < views.size(); ++i) {
        for (int k = 0; k < 3; ++k) {
          views[i].gain[k] =
              static_cast<float>(std::exp(-std::clamp(model.log_gain[i][k], -max_log, max_log)));
        }
      }
      if (stats) stats->exposure = model;
    } else {
      const auto& gains = lattice.channel_gains();
      for (size_t i = 0; i < views.size(); ++i) {
        views[i].gain = cv::Vec3f(static_cast<float>(gains[i][0]), static_cast<float>(gains[i][1]),
                                  static_cast<float>(gains[i][2]));
      }
    }
  }

  LabelStitcher stitcher(rows, cols, options);
  for (const ViewMap& v : views) {
    const double g[3] = {v.gain[0], v.gain[1], v.gain[2]};
    stitcher.DeclareView(v.frame_offset, g);
  }

  // Visits the cells of view v that `wanted` accepts, row by row, with their
  // footprints; `take` gets the usable ones. Rows run in parallel.
  auto visit = [&](const ViewMap& v, auto wanted, auto take) {
    tbb::parallel_for(tbb::blocked_range<int>(0, rows, 8),
                      [&](const tbb::blocked_range<int>& range) {
                        RowWindow window(mapper, v, cols);
                        int64_t mapped = 0;
                        for (int r = range.begin(); r < range.end(); ++r) {
                          int a = 0, b = 0;
                          if (!mapper.RowColumnRange(v.image_from_bev, v.above, r, &a, &b))
                            continue;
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
                            if (r + 1 < rows) window.Ensure(r + 1, lo, hi, &mapped);
                            const float* px = window.X(r);
                            const float* py = window.Y(r);
                            const float* px_up = r > 0 ? window.X(r - 1) : nullptr;
                            const float* py_up = r > 0 ? window.Y(r - 1) : nullptr;
                            const float* px_down = r + 1 < rows ? window.X(r + 1) : nullptr;
                            const float* py_down = r + 1 < rows ? window.Y(r + 1) : nullptr;
                            for (int c = lo; c < hi; ++c) {
                              if (!(px[c] == px[c])) continue;
                              float density;
                              cv::Vec4f footprint;
                              if (mapper.FinishCell(px, py, px_up, py_up, px_down, py_down, c,
                                                    &density, &footprint) != CellStatus::kValid ||
                                  !usable(density)) {
                                continue;
                              }
                              take(r, c, px[c], py[c], density, footprint);
                            }
                            lo = hi;
                          }
                        }
                        mapped_total += mapped;
                      });
  };

  if (options.policy == FusionPolicy::kLatest) {
    // From the last view back: a cell's first usable view is its latest.
    std::vector<uint8_t> decided(static_cast<size_t>(rows) * cols, 0);
    for (size_t i = views.size(); i-- > 0;) {
      const ViewMap& v = views[i];
      const PyramidSampler sampler(*v.pyramid);
      std::atomic<int64_t> sampled{0};
      visit(
          v, [&](int r, int c) { return decided[static_cast<size_t>(r) * cols + c] == 0; },
          [&](int r, int c, float x, float y, float density, const cv::Vec4f& footprint) {
            float acc[3] = {0.f, 0.f, 0.f};
            sampler.Sample(x, y, footprint, acc);
            stitcher.InsertSample(r, c, corrected(v, x, y, acc), density, v.frame_offset,
                                  v.time_offset);
            decided[static_cast<size_t>(r) * cols + c] = 1;
            sampled.fetch_add(1, std::memory_order_relaxed);
          });
      samples_total += sampled.load();
    }
  } else {
    // Rank every visible cell's densities; sample only the kept ones.
    const int slots = stitcher.slots();
    std::vector<Choice> kept(static_cast<size_t>(rows) * cols * slots);
    std::vector<uint8_t> counts(static_cast<size_t>(rows) * cols, 0);
    for (size_t i = 0; i < views.size(); ++i) {
      const ViewMap& v = views[i];
      const int32_t bin = stitcher.TimeBin(v.frame_offset, v.time_offset);
      visit(
          v, [](int, int) { return true; },
          [&](int r, int c, float x, float y, float density, const cv::Vec4f& footprint) {
            const size_t index = static_cast<size_t>(r) * cols + c;
            stitch_detail::InsertRanked(
                options.policy, slots, &kept[index * slots], &counts[index],
                Choice{density, bin, static_cast<uint16_t>(i), x, y, footprint});
          });
    }
    std::vector<PyramidSampler> samplers;
    samplers.reserve(views.size());
    for (const ViewMap& v : views) samplers.emplace_back(*v.pyramid);
    tbb::parallel_for(
        tbb::blocked_range<int>(0, rows, 8), [&](const tbb::blocked_range<int>& range) {
          int64_t sampled = 0;
          Choice cell[16];
          for (int r = range.begin(); r < range.end(); ++r) {
            for (int c = 0; c < cols; ++c) {
              const size_t index = static_cast<size_t>(r) * cols + c;
              const int count = counts[index];
              if (count == 0) continue;
              std::copy(&kept[index * slots], &kept[index * slots] + count, cell);
              // The reference inserts in view order; so do we (see InsertRanked).
              std::sort(cell, cell + count,
                        [](const Choice& a, const Choice& b) { return a.view < b.view; });
              for (int k = 0; k < count; ++k) {
                const ViewMap& v = views[cell[k].view];
                float acc[3] = {0.f, 0.f, 0.f};
                samplers[cell[k].view].Sample(cell[k].x, cell[k].y, cell[k].footprint, acc);
                ++sampled;
                stitcher.InsertSample(r, c, corrected(v, cell[k].x, cell[k].y, acc),
                                      cell[k].density, v.frame_offset, v.time_offset);
              }
            }
          }
          samples_total += sampled;
        });
  }
  if (stats) {
    stats->cells_mapped = mapped_total.load();
    stats->samples = samples_total.load();
    stats->lattice_stride = stride;
  }
  return stitcher.Finish();
}

}  // namespace bipm
