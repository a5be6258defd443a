#include "bev/sampling_map.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "bev/homography.h"
#include "core/error.h"

namespace bipm {

LensTable::LensTable(const CameraModel& camera, int margin)
    : margin_(margin),
      table_width_(camera.width() + 2 * margin),
      table_height_(camera.height() + 2 * margin) {
  BIPM_CHECK(margin >= 0 && margin <= 4096, "lens table: margin must be in [0, 4096], got ",
             margin);
  BIPM_CHECK(table_width_ >= 2 && table_height_ >= 2, "lens table: image too small");
  xy_.resize(2 * static_cast<size_t>(table_width_) * table_height_);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  tbb::parallel_for(0, table_height_, [&](int row) {
    float* out = &xy_[2 * static_cast<size_t>(row) * table_width_];
    for (int col = 0; col < table_width_; ++col) {
      const auto raw = camera.UndistortedToRaw(Eigen::Vector2d(col - margin_, row - margin_));
      out[2 * col] = raw ? static_cast<float>(raw->x()) : nan;
      out[2 * col + 1] = raw ? static_cast<float>(raw->y()) : nan;
    }
  });
}

void BevMapOptions::Validate() const { ValidateFields(*this, "BEV map"); }

BevMapper::BevMapper(std::shared_ptr<const CameraModel> camera, const Pose& vehicle_from_camera,
                     const RoadPlane& plane, const BevGrid& grid, cv::Mat ego_mask,
                     const BevMapOptions& options)
    : camera_(std::move(camera)),
      vehicle_from_camera_(vehicle_from_camera),
      plane_(plane),
      grid_(grid),
      ego_mask_(std::move(ego_mask)),
      options_(options) {
  BIPM_CHECK(camera_ != nullptr, "BEV map: no camera model");
  options_.Validate();
  plane_.Validate();
  grid_.Validate();
  if (!ego_mask_.empty()) {
    BIPM_CHECK(ego_mask_.type() == CV_8UC1 && ego_mask_.cols == camera_->width() &&
                   ego_mask_.rows == camera_->height(),
               "BEV map: ego mask must be 8-bit single channel ", camera_->width(), "x",
               camera_->height(), ", got ", ego_mask_.cols, "x", ego_mask_.rows);
  }
  lens_ = std::make_shared<LensTable>(*camera_, options_.lens_margin);
}

BevSamplingMap BevMapper::MapPair(const Pose& vehicle_j_from_vehicle_i) const {
  BevSamplingMap map;
  MapPair(vehicle_j_from_vehicle_i, &map);
  return map;
}

void BevMapper::MapPair(const Pose& vehicle_j_from_vehicle_i, BevSamplingMap* map) const {
  const Eigen::Matrix3d h =
      ImageJFromBevI(*camera_, vehicle_from_camera_, plane_, grid_, vehicle_j_from_vehicle_i);
  MapHomography(h, CameraAbovePlane(vehicle_from_camera_, plane_, vehicle_j_from_vehicle_i), map);
}

namespace {

// Footprint of one cell from the Jacobian columns a = d raw / du, b = d raw / dv.
struct Footprint {
  float level, step_x, step_y, taps, density;
};

Footprint FootprintFromJacobian(double ax, double ay, double bx, double by,
                                const BevMapOptions& options) {
  Footprint f;
  f.density = static_cast<float>(std::sqrt(std::abs(ax * by - ay * bx)));
  if (!options.anti_alias) {
    f.level = 0;
    f.step_x = f.step_y = 0;
    f.taps = 1;
    return f;
  }
  // Singular values and major direction of J from the eigen-decomposition of J J^T.
  const double m00 = ax * ax + bx * bx, m11 = ay * ay + by * by, m01 = ax * ay + bx * by;
  const double half_trace = 0.5 * (m00 + m11);
  const double root = std::sqrt(std::max(0.0, half_trace * half_trace - (m00 * m11 - m01 * m01)));
  const double major = std::sqrt(half_trace + root);
  const double minor = std::sqrt(std::max(0.0, half_trace - root));
  double ex, ey;
  if (std::abs(m01) > 1e-12 * (m00 + m11)) {
    ex = m01;
    ey = (half_trace + root) - m00;
  } else {
    ex = m00 >= m11 ? 1.0 : 0.0;
    ey = m00 >= m11 ? 0.0 : 1.0;
  }
  // sqrt, not hypot: ex and ey are far from overflow, and hypot is slow.
  const double norm = std::sqrt(ex * ex + ey * ey);
  ex /= norm;
  ey /= norm;
  const int max_aniso = options.max_anisotropy;
  const double width = std::max({minor, major / max_aniso, 1e-9});
  const double unclamped = std::log2(width) + options.mip_bias;
  const double level = std::clamp(unclamped, 0.0, static_cast<double>(options.max_levels - 1));
  // The footprint one tap covers at this level (the width itself unless the
  // level was clamped).
  const double texel = level == unclamped ? width : std::exp2(level - options.mip_bias);
  const int taps = std::clamp(static_cast<int>(std::ceil(major / texel - 1e-3)), 1, max_aniso);
  f.level = static_cast<float>(level);
  f.taps = static_cast<float>(taps);
  f.step_x = static_cast<float>(major * ex / taps);
  f.step_y = static_cast<float>(major * ey / taps);
  return f;
}

}  // namespace

cv::Vec4f CellFootprint(double ax, double ay, double bx, double by, const BevMapOptions& options,
                        float* density) {
  const Footprint f = FootprintFromJacobian(ax, ay, bx, by, options);
  if (density) *density = f.density;
  return cv::Vec4f(f.level, f.step_x, f.step_y, f.taps);
}

bool BevMapper::RowColumnRange(const Eigen::Matrix3d& image_from_bev, bool camera_above_plane,
                               int r, int* c0, int* c1) const {
  const int cols = grid_.cols();
  if (!camera_above_plane) return false;
  // q(c) = q0 + c dq. Each condition is a linear inequality a + b c >= 0:
  // depth q_z > min_depth, and 0 <= u + margin <= table width - 1 (times q_z),
  // the same for v.
  const Eigen::Vector3d q0 = image_from_bev * Eigen::Vector3d(0.0, r, 1.0);
  const Eigen::Vector3d dq = image_from_bev.col(0);
  const double margin = lens_->margin();
  const double max_u = camera_->width() + 2.0 * margin - 1.0;
  const double max_v = camera_->height() + 2.0 * margin - 1.0;
  double lo = 0.0, hi = cols - 1.0;
  auto require = [&](double a, double b) {  // a + b c >= 0
    if (b == 0.0) {
      if (a < 0.0) lo = hi + 1.0;  // never
      return;
    }
    const double root = -a / b;
    if (b > 0.0) {
      lo = std::max(lo, root);
    } else {
      hi = std::min(hi, root);
    }
  };
  require(q0.z() - options_.min_depth, dq.z());
  require(q0.x() + margin * q0.z(), dq.x() + margin * dq.z());
  require(max_u * q0.z() - (q0.x() + margin * q0.z()), max_u * dq.z() - (dq.x() + margin * dq.z()));
  require(q0.y() + margin * q0.z(), dq.y() + margin * dq.z());
  require(max_v * q0.z() - (q0.y() + margin * q0.z()), max_v * dq.z() - (dq.y() + margin * dq.z()));
  if (!(lo <= hi)) return false;
  constexpr double kWiden = 2.0;
  *c0 = static_cast<int>(std::max(0.0, std::floor(lo - kWiden)));
  *c1 = static_cast<int>(std::min(static_cast<double>(cols), std::floor(hi + kWiden) + 1.0));
  return *c0 < *c1;
}

void BevMapper::MapRow(const Eigen::Matrix3d& image_from_bev, bool camera_above_plane, int r,
                       int c0, int c1, float* px, float* py, uint8_t* st) const {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const double min_depth = options_.min_depth;
  const LensTable& lens = *lens_;
  // Row r: q(c) = q0 + c * dq.
  const Eigen::Vector3d q0 = image_from_bev * Eigen::Vector3d(0.0, r, 1.0);
  const Eigen::Vector3d dq = image_from_bev.col(0);
  for (int c = c0; c < c1; ++c) {
    const Eigen::Vector3d q = q0 + c * dq;
    px[c] = py[c] = nan;
    CellStatus status = CellStatus::kValid;
    if (!camera_above_plane || !(q.z() > min_depth)) {
      status = CellStatus::kBehindCamera;
    } else {
      const double inv = 1.0 / q.z();
      if (!lens.Lookup(q.x() * inv, q.y() * inv, &px[c], &py[c])) {
        px[c] = py[c] = nan;
        status = CellStatus::kOutsideLens;
      }
    }
    if (st) st[c] = static_cast<uint8_t>(status);
  }
}

CellStatus BevMapper::RawPointStatus(float x, float y) const {
  const float max_x = static_cast<float>(camera_->width() - 1);
  const float max_y = static_cast<float>(camera_->height() - 1);
  if (!(x >= 0.f && y >= 0.f && x <= max_x && y <= max_y)) return CellStatus::kOutsideImage;
  if (!ego_mask_.empty() &&
      ego_mask_.at<uint8_t>(static_cast<int>(y + 0.5f), static_cast<int>(x + 0.5f)) != 0) {
    return CellStatus::kEgoVehicle;
  }
  return CellStatus::kValid;
}

CellStatus BevMapper::FinishCell(const float* px, const float* py, const float* px_up,
                                 const float* py_up, const float* px_down, const float* py_down,
                                 int c, float* density, cv::Vec4f* footprint, float vote_scale,
                                 cv::Vec4f* vote_footprint) const {
  const int cols = grid_.cols();
  auto has = [](float value) { return value == value; };
  const float x = px[c], y = py[c];
  const CellStatus status = RawPointStatus(x, y);
  if (status != CellStatus::kValid) return status;
  // Jacobian by differences between neighbouring cells: central where both
  // neighbours have positions, one-sided at the edges.
  const bool left = c > 0 && has(px[c - 1]);
  const bool right = c + 1 < cols && has(px[c + 1]);
  double ax = 0, ay = 0, bx = 0, by = 0;
  if (left && right) {
    ax = 0.5 * (px[c + 1] - px[c - 1]);
    ay = 0.5 * (py[c + 1] - py[c - 1]);
  } else if (right) {
    ax = px[c + 1] - x;
    ay = py[c + 1] - y;
  } else if (left) {
    ax = x - px[c - 1];
    ay = y - py[c - 1];
  }
  const bool up = px_up && has(px_up[c]);
  const bool down = px_down && has(px_down[c]);
  if (up && down) {
    bx = 0.5 * (px_down[c] - px_up[c]);
    by = 0.5 * (py_down[c] - py_up[c]);
  } else if (down) {
    bx = px_down[c] - x;
    by = py_down[c] - y;
  } else if (up) {
    bx = x - px_up[c];
    by = y - py_up[c];
  }
  if (!(left || right) || !(up || down)) {
    // An isolated cell (a one-cell grid or a lens hole around it): treat it
    // as a point sample.
    ax = by = 1.0;
    ay = bx = 0.0;
  }
  const Footprint f = FootprintFromJacobian(ax, ay, bx, by, options_);
  *density = f.density;
  *footprint = cv::Vec4f(f.level, f.step_x, f.step_y, f.taps);
  if (vote_footprint) {
    const Footprint v = FootprintFromJacobian(vote_scale * ax, vote_scale * ay, vote_scale * bx,
                                              vote_scale * by, options_);
    *vote_footprint = cv::Vec4f(v.level, v.step_x, v.step_y, v.taps);
  }
  return CellStatus::kValid;
}

void BevMapper::MapHomography(const Eigen::Matrix3d& image_from_bev, bool camera_above_plane,
                              BevSamplingMap* map) const {
  const int rows = grid_.rows(), cols = grid_.cols();
  map->rows = rows;
  map->cols = cols;
  map->image_width = camera_->width();
  map->image_height = camera_->height();
  map->image_from_bev = image_from_bev;
  map->raw_x.create(rows, cols, CV_32FC1);
  map->raw_y.create(rows, cols, CV_32FC1);
  map->valid.create(rows, cols, CV_8UC1);
  map->status.create(rows, cols, CV_8UC1);
  map->density.create(rows, cols, CV_32FC1);
  map->footprint.create(rows, cols, CV_32FC4);

  // Pass 1: raw position of every cell the lens can place (NaN otherwise).
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 8), [&](const tbb::blocked_range<int>& range) {
    for (int r = range.begin(); r < range.end(); ++r) {
      MapRow(image_from_bev, camera_above_plane, r, 0, cols, map->raw_x.ptr<float>(r),
             map->raw_y.ptr<float>(r), map->status.ptr<uint8_t>(r));
    }
  });

  // Pass 2: footprint, density and the image and ego-mask tests.
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 8), [&](const tbb::blocked_range<int>& range) {
    for (int r = range.begin(); r < range.end(); ++r) {
      const float* px = map->raw_x.ptr<float>(r);
      const float* py = map->raw_y.ptr<float>(r);
      const float* px_up = r > 0 ? map->raw_x.ptr<float>(r - 1) : nullptr;
      const float* py_up = r > 0 ? map->raw_y.ptr<float>(r - 1) : nullptr;
      const float* px_down = r + 1 < rows ? map->raw_x.ptr<float>(r + 1) : nullptr;
      const float* py_down = r + 1 < rows ? map->raw_y.ptr<float>(r + 1) : nullptr;
      uint8_t* st = map->status.ptr<uint8_t>(r);
      uint8_t* valid = map->valid.ptr<uint8_t>(r);
      float* density = map->density.ptr<float>(r);
      cv::Vec4f* footprint = map->footprint.ptr<cv::Vec4f>(r);
      for (int c = 0; c < cols; ++c) {
        valid[c] = 0;
        density[c] = 0.f;
        footprint[c] = cv::Vec4f(0, 0, 0, 0);
        if (st[c] != static_cast<uint8_t>(CellStatus::kValid)) continue;
        const CellStatus status =
            FinishCell(px, py, px_up, py_up, px_down, py_down, c, &density[c], &footprint[c]);
        st[c] = static_cast<uint8_t>(status);
        if (status == CellStatus::kValid) valid[c] = 255;
      }
    }
  });

  // Pass 3: invalid cells get -1 positions (what cv::remap treats as outside).
  int valid_count = 0;
  float max_level = 0.f;
  for (int r = 0; r < rows; ++r) {
    float* px = map->raw_x.ptr<float>(r);
    float* py = map->raw_y.ptr<float>(r);
    const uint8_t* valid = map->valid.ptr<uint8_t>(r);
    const cv::Vec4f* footprint = map->footprint.ptr<cv::Vec4f>(r);
    for (int c = 0; c < cols; ++c) {
      if (valid[c]) {
        ++valid_count;
        max_level = std::max(max_level, footprint[c][0]);
      } else {
        px[c] = py[c] = -1.f;
      }
    }
  }
  map->valid_count = valid_count;
  map->levels_needed = static_cast<int>(std::ceil(max_level)) + 1;
}

}  // namespace bipm
