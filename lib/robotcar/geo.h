// Geodetic helpers over GeographicLib: a local metric frame around an origin
// and the UTM zone strings of the RobotCar CSVs ("30U").
#pragma once

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "robotcar/problems.h"

namespace GeographicLib {
class LocalCartesian;
}

namespace bipm {

// Local tangent-plane frame at (lat0, lon0, alt0) on the WGS84 ellipsoid.
class LocalFrame {
 public:
  // Degrees and metres; throws Error for latitude outside [-90, 90] or
  // longitude outside [-180, 180].
  LocalFrame(double latitude0, double longitude0, double altitude0);
  ~LocalFrame();
  LocalFrame(const LocalFrame& other);
  LocalFrame& operator=(const LocalFrame& other);

  // East, north, up metres of a geodetic point.
  Eigen::Vector3d Enu(double latitude, double longitude, double altitude) const;
  // North, east, down metres (the RobotCar INS axes).
  Eigen::Vector3d Ned(double latitude, double longitude, double altitude) const;
  double latitude0() const { return latitude0_; }
  double longitude0() const { return longitude0_; }
  double altitude0() const { return altitude0_; }

 private:
  double latitude0_, longitude0_, altitude0_;
  std::unique_ptr<GeographicLib::LocalCartesian> frame_;
};

struct UtmZone {
  int zone = 0;  // 1..60
  bool northern = true;
  std::string ToString() const;  // e.g. "30 north" (the band letter is not kept)
};

// Parses "30U", "30", "30 U" (band letters C..X without I and O; N and above
// are northern; a bare number is taken as northern). nullopt when malformed.
std::optional<UtmZone> ParseUtmZone(const std::string& text);

// UTM northing/easting of a geodetic point in a given zone (which may be a
// neighbour of the point's own zone, so that a track crossing a zone border
// stays in one metric frame). nullopt for invalid coordinates.
struct UtmPoint {
  double northing = 0;
  double easting = 0;
};
std::optional<UtmPoint> GeodeticToUtm(double latitude, double longitude, const UtmZone& zone);

// Plausible WGS84 coordinates.
bool ValidLatLon(double latitude, double longitude);

// The checks every geodetic CSV row (ins.csv, gps.csv) shares: latitude and
// longitude in range, a parseable UTM zone, a timestamp after the previous
// row's (nullptr for the first row). On failure it records a Problem naming
// file and line and returns nullopt, so the caller skips the row.
std::optional<UtmZone> ValidateGeodeticRow(double latitude, double longitude,
                                           const std::string& zone_field, int64_t timestamp,
                                           const int64_t* previous_timestamp,
                                           const std::string& file, int64_t line,
                                           std::vector<Problem>* problems);

}  // namespace bipm
