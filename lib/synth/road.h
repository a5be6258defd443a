// The synthetic road: a centreline of straight segments and arcs in the world
// (x north, y east) with an elevation profile along it, and the fast world ->
// curvilinear (s along, d to the right) lookup that every rendered ray needs.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "geometry/pose.h"

namespace bipm {

struct RoadSegment {
  double s0 = 0, length = 0;  // arc length at the start, and length (m)
  double x0 = 0, y0 = 0;      // start point (world x north, y east)
  double heading0 = 0;        // radians from north, clockwise
  double curvature = 0;       // 1/m, positive turns right (clockwise)
  double cos0 = 1, sin0 = 0;  // of heading0 (every rendered ray needs them)
};

class RoadCentreline {
 public:
  // Segments: (length, curvature) pairs, starting at (x0, y0, heading0) with arc length s_begin.
  RoadCentreline(double s_begin, double x0, double y0, double heading0,
                 const std::vector<std::pair<double, double>>& length_curvature);

  double s_begin() const { return segments_.front().s0; }
  double s_end() const { return segments_.back().s0 + segments_.back().length; }
  // World point at (s, d) (d metres to the right) and the heading there.
  Eigen::Vector2d Point(double s, double d) const;
  double Heading(double s) const;
  // World (x, y) -> (s, d); exact (analytic projection onto the nearest segment).
  Eigen::Vector2d ToCurvilinear(double x, double y) const;
  // Same, with the Jacobian d(s, d) / d(x, y) at (x, y): rows (t / (1 - k d))
  // and n, t and n the unit tangent and right normal at the foot point. The
  // renderer projects one point per pixel and moves its sub-samples with it
  // (second-order error: |delta|^2 * k / 2, 1 mm for 0.4 m on a 60 m curve).
  Eigen::Vector2d ToCurvilinear(double x, double y, Eigen::Matrix2d* jacobian) const;

  // Elevation profile: z (down, metres) of the road surface at arc length s;
  // a smooth ramp of grade `grade` between s_a and s_b (0 outside: flat).
  void SetSlope(double s_a, double s_b, double grade);
  double Elevation(double s) const;
  double Grade(double s) const;  // rise per metre at s (uphill positive)
  bool has_slope() const { return slope_grade_ != 0.0; }
  double min_elevation() const { return min_z_; }
  double max_elevation() const { return max_z_; }
  // world_from_road at the road point (s, d): x along the road, y right, z down
  // along the surface normal (the road pitches with the grade).
  Pose WorldFromRoadAt(double s, double d) const;

 private:
  const RoadSegment& SegmentAt(double s) const;
  Eigen::Vector2d ProjectOnto(const RoadSegment& seg, double x, double y, double* distance_outside,
                              Eigen::Matrix2d* jacobian = nullptr) const;
  void BuildLookup();

  std::vector<RoadSegment> segments_;
  // Lookup grid over the road's surroundings: up to two candidate segments per cell.
  double grid_x0_ = 0, grid_y0_ = 0, grid_cell_ = 2.0;
  int grid_w_ = 0, grid_h_ = 0;
  std::vector<std::array<int16_t, 2>> grid_;
  double slope_a_ = 0, slope_b_ = 0, slope_grade_ = 0, ramp_ = 0;
  double min_z_ = 0, max_z_ = 0;
};

}  // namespace bipm
