// The road plane relative to the vehicle frame, and the BEV grid on it.
//
// Road frame: origin at the foot of the perpendicular from the vehicle origin
// to the road, z down along the road normal, x the vehicle's forward axis
// projected onto the road, y to the right.
//   road_from_vehicle = [Ry(pitch) * Rx(roll) | (0, 0, -height)]
// Pitch positive is nose-up, so a camera looking down at the road has a
// negative pitch. The road surface is z_road = 0; the vehicle origin sits at
// z_road = -height (above the road, since z points down).
#pragma once

#include <Eigen/Core>

#include "geometry/pose.h"

namespace bipm {

struct RoadPlane {
  double height = 1.5;  // metres from the vehicle origin down to the road
  double pitch = 0.0;   // radians, SDK sign convention
  double roll = 0.0;    // radians
  Pose RoadFromVehicle() const;
  Pose VehicleFromRoad() const { return RoadFromVehicle().inverse(); }
  void Validate() const;
};

// vehicle_i_from_vehicle_j restricted to a motion along the road plane: x, y
// and yaw in the road frame, with height, pitch and roll as the plane says.
// Both frames stand on the same plane, which every label frame assumes
// already; a VO chain's out-of-plane errors (pitch and height drift) would
// stretch a far view's cells along the road (a 0.05 deg tilt moves a cell
// 10 m off by 6 cm), so they are removed rather than trusted.
Pose PlanarMotion(const Pose& vehicle_i_from_vehicle_j, const RoadPlane& plane);

// BEV grid in the road frame. Row 0 is the far edge, columns increase to the
// vehicle's right; cell (r, c) is centred on the road point
//   x = x_max - (r + 0.5) * resolution,  y = y_min + (c + 0.5) * resolution.
// Pixel (r, c) in OpenCV terms is (u = c, v = r): integer pixel coordinates
// are pixel centres throughout the project.
struct BevGrid {
  double x_min = 4.0;        // metres ahead of the vehicle origin (near edge)
  double x_max = 29.6;       // far edge; (x_max - x_min) / resolution rows
  double y_min = -6.4;       // left edge (negative y is left)
  double y_max = 6.4;        // right edge
  double resolution = 0.05;  // metres per BEV pixel
  int rows() const;
  int cols() const;
  // Road-frame point (z = 0) at the centre of cell (r, c); r, c may be fractional.
  Eigen::Vector2d CellCenter(double row, double col) const;
  // Fractional (row, col) of a road point; inverse of CellCenter.
  Eigen::Vector2d CellOf(double x, double y) const;
  // 3x3 matrix mapping homogeneous BEV pixel (u = col, v = row, 1) to road (x, y, 1).
  Eigen::Matrix3d RoadFromBevPixel() const;
  // Throws Error on a bad grid (non-positive size, absurd cell count).
  void Validate(int multiple_of = 1) const;
};

}  // namespace bipm
