#include "synth/road.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace bipm {
namespace {

double WrapAngle(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a < -M_PI) a += 2 * M_PI;
  return a;
}

}  // namespace

RoadCentreline::RoadCentreline(double s_begin, double x0, double y0, double heading0,
                               const std::vector<std::pair<double, double>>& length_curvature) {
  BIPM_CHECK(!length_curvature.empty() && length_curvature.size() < 30000,
             "road: bad segment list");
  double s = s_begin, x = x0, y = y0, h = heading0;
  for (const auto& [length, curvature] : length_curvature) {
    BIPM_CHECK(length > 0 && std::isfinite(length), "road: segment length must be > 0");
    RoadSegment seg{s, length, x, y, h, curvature, std::cos(h), std::sin(h)};
    segments_.push_back(seg);
    s += length;
    h += curvature * length;
    const Eigen::Vector2d end = Point(s, 0.0);
    x = end.x();
    y = end.y();
  }
  BuildLookup();
}

const RoadSegment& RoadCentreline::SegmentAt(double s) const {
  auto it = std::upper_bound(segments_.begin(), segments_.end(), s,
                             [](double value, const RoadSegment& seg) { return value < seg.s0; });
  if (it == segments_.begin()) return segments_.front();
  return *(it - 1);
}

Eigen::Vector2d RoadCentreline::Point(double s, double d) const {
  const RoadSegment& seg = SegmentAt(s);
  // Past the last segment the road continues straight on.
  double sigma = s - seg.s0;
  const bool beyond = &seg == &segments_.back() && sigma > seg.length;
  const double arc = beyond ? seg.length : sigma;
  const double k = seg.curvature;
  Eigen::Vector2d p;
  double h;
  if (std::abs(k) < 1e-12) {
    p = {seg.x0 + arc * std::cos(seg.heading0), seg.y0 + arc * std::sin(seg.heading0)};
    h = seg.heading0;
  } else {
    h = seg.heading0 + k * arc;
    // Centre of curvature is 1/k along the right normal n = (-sin h, cos h).
    const Eigen::Vector2d c(seg.x0 - std::sin(seg.heading0) / k,
                            seg.y0 + std::cos(seg.heading0) / k);
    p = c + Eigen::Vector2d(std::sin(h), -std::cos(h)) / k;
  }
  if (beyond) p += (sigma - seg.length) * Eigen::Vector2d(std::cos(h), std::sin(h));
  return p + d * Eigen::Vector2d(-std::sin(h), std::cos(h));
}

double RoadCentreline::Heading(double s) const {
  const RoadSegment& seg = SegmentAt(s);
  return seg.heading0 + seg.curvature * std::clamp(s - seg.s0, 0.0, seg.length);
}

Eigen::Vector2d RoadCentreline::ProjectOnto(const RoadSegment& seg, double x, double y,
                                            double* distance_outside,
                                            Eigen::Matrix2d* jacobian) const {
  const double k = seg.curvature;
  double sigma, d;
  double tx, ty;  // unit tangent at the foot point; the right normal is (-ty, tx)
  if (std::abs(k) < 1e-12) {
    const double dx = x - seg.x0, dy = y - seg.y0;
    const double c = seg.cos0, s = seg.sin0;
    sigma = dx * c + dy * s;
    d = -dx * s + dy * c;
    tx = c;
    ty = s;
  } else {
    const double cx = seg.x0 - seg.sin0 / k, cy = seg.y0 + seg.cos0 / k;
    const double px = x - cx, py = y - cy;
    const double r = std::hypot(px, py);
    const double sign = k > 0 ? 1.0 : -1.0;
    d = 1.0 / k - sign * r;
    // The right normal at the foot point is -sign * (p - c) / r; heading from n = (-sin h, cos h).
    const double nx = -sign * px / std::max(r, 1e-12), ny = -sign * py / std::max(r, 1e-12);
    const double h = std::atan2(-nx, ny);
    const double mid = seg.heading0 + 0.5 * k * seg.length;
    sigma = 0.5 * seg.length + WrapAngle(h - mid) / k;
    tx = ny;
    ty = -nx;
  }
  const bool first = &seg == &segments_.front(), last = &seg == &segments_.back();
  double outside = 0.0;
  if (sigma < 0 && !first) outside = -sigma;
  if (sigma > seg.length && !last) outside = sigma - seg.length;
  if (distance_outside) *distance_outside = outside;
  if (jacobian) {
    // Offsets along the road shrink by (1 - k d) at d to the right of the centreline.
    const double along = 1.0 / std::max(1.0 - k * d, 1e-6);
    *jacobian << tx * along, ty * along, -ty, tx;
  }
  return {seg.s0 + sigma, d};
}

void RoadCentreline::BuildLookup() {
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (double s = s_begin(); s <= s_end(); s += 1.0) {
    const Eigen::Vector2d p = Point(s, 0);
    xmin = std::min(xmin, p.x());
    xmax = std::max(xmax, p.x());
    ymin = std::min(ymin, p.y());
    ymax = std::max(ymax, p.y());
  }
  const double margin = 120.0;
  grid_x0_ = xmin - margin;
  grid_y0_ = ymin - margin;
  grid_w_ = static_cast<int>(std::ceil((ymax - ymin + 2 * margin) / grid_cell_));
  grid_h_ = static_cast<int>(std::ceil((xmax - xmin + 2 * margin) / grid_cell_));
  BIPM_CHECK(static_cast<double>(grid_w_) * grid_h_ < 5e7, "road: too long for the lookup grid");
  grid_.assign(static_cast<size_t>(grid_w_) * grid_h_, {-1, -1});
  const double slack = 2.0 * grid_cell_;
  for (int r = 0; r < grid_h_; ++r) {
    for (int c = 0; c < grid_w_; ++c) {
      const double x = grid_x0_ + (r + 0.5) * grid_cell_, y = grid_y0_ + (c + 0.5) * grid_cell_;
      double best = 1e300, second = 1e300;
      int best_i = 0, second_i = -1;
      for (size_t i = 0; i < segments_.size(); ++i) {
        double outside;
        const Eigen::Vector2d sd = ProjectOnto(segments_[i], x, y, &outside);
        const double score = std::hypot(sd.y(), outside);
        if (score < best) {
          second = best;
          second_i = best_i;
          best = score;
          best_i = static_cast<int>(i);
        } else if (score < second) {
          second = score;
          second_i = static_cast<int>(i);
        }
      }
      auto& cell = grid_[static_cast<size_t>(r) * grid_w_ + c];
      cell[0] = static_cast<int16_t>(best_i);
      cell[1] = static_cast<int16_t>(second <= best + slack ? second_i : -1);
    }
  }
}

Eigen::Vector2d RoadCentreline::ToCurvilinear(double x, double y) const {
  return ToCurvilinear(x, y, nullptr);
}

Eigen::Vector2d RoadCentreline::ToCurvilinear(double x, double y, Eigen::Matrix2d* jacobian) const {
  const int r =
      std::clamp(static_cast<int>(std::floor((x - grid_x0_) / grid_cell_)), 0, grid_h_ - 1);
  const int c =
      std::clamp(static_cast<int>(std::floor((y - grid_y0_) / grid_cell_)), 0, grid_w_ - 1);
  const auto& cell = grid_[static_cast<size_t>(r) * grid_w_ + c];
  double outside0;
  Eigen::Vector2d best = ProjectOnto(segments_[cell[0]], x, y, &outside0, jacobian);
  if (cell[1] >= 0) {
    double outside1;
    Eigen::Matrix2d other_jacobian;
    const Eigen::Vector2d other =
        ProjectOnto(segments_[cell[1]], x, y, &outside1, jacobian ? &other_jacobian : nullptr);
    if (other.y() * other.y() + outside1 * outside1 < best.y() * best.y() + outside0 * outside0) {
      best = other;
      if (jacobian) *jacobian = other_jacobian;
    }
  }
  return best;
}

void RoadCentreline::SetSlope(double s_a, double s_b, double grade) {
  slope_a_ = s_a;
  slope_b_ = s_b;
  slope_grade_ = grade;
  ramp_ = std::min(15.0, (s_b - s_a) / 3.0);
  min_z_ = std::min(0.0, Elevation(s_b + 1.0));
  max_z_ = std::max(0.0, Elevation(s_b + 1.0));
}

double RoadCentreline::Grade(double s) const {
  if (slope_grade_ == 0.0 || s <= slope_a_ || s >= slope_b_) return 0.0;
  const double g = slope_grade_;
  if (s < slope_a_ + ramp_) return g * 0.5 * (1 - std::cos(M_PI * (s - slope_a_) / ramp_));
  if (s > slope_b_ - ramp_) return g * 0.5 * (1 + std::cos(M_PI * (s - slope_b_ + ramp_) / ramp_));
  return g;
}

double RoadCentreline::Elevation(double s) const {
  if (slope_grade_ == 0.0 || s <= slope_a_) return 0.0;
  const double g = slope_grade_, L = ramp_;
  double rise;
  if (s < slope_a_ + L) {
    const double u = (s - slope_a_) / L;
    rise = g * L * 0.5 * (u - std::sin(M_PI * u) / M_PI);
  } else if (s <= slope_b_ - L) {
    rise = g * L * 0.5 + g * (s - slope_a_ - L);
  } else {
    const double u = std::min(1.0, (s - slope_b_ + L) / L);
    rise = g * L * 0.5 + g * (slope_b_ - slope_a_ - 2 * L) +
           g * L * 0.5 * (u + std::sin(M_PI * u) / M_PI);
  }
  return -rise;  // z is down: uphill means negative z
}

Pose RoadCentreline::WorldFromRoadAt(double s, double d) const {
  const Eigen::Vector2d p = Point(s, d);
  Pose pose = Pose::Identity();
  pose.linear() = RotationZ(Heading(s)) * RotationY(std::atan(Grade(s)));
  pose.translation() = Eigen::Vector3d(p.x(), p.y(), Elevation(s));
  return pose;
}

}  // namespace bipm
