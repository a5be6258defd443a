// gps/gps.csv: raw GPS fixes (~5 Hz).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <vector>

#include "robotcar/geo.h"
#include "robotcar/problems.h"

namespace bipm {

struct GpsRow {
  int64_t timestamp = 0;
  int num_satellites = 0;
  double latitude = 0, longitude = 0, altitude = 0;  // degrees, metres
  double latitude_sigma = 0, longitude_sigma = 0, altitude_sigma = 0;
  double northing = 0, easting = 0, down = 0;  // UTM metres in `zone`
  UtmZone zone;
  int64_t line = 0;
};

struct GpsData {
  std::vector<GpsRow> rows;
  std::vector<Problem> problems;
  // Metric frame at the first fix; ned[i] is rows[i] in it (north, east,
  // down metres), computed from latitude/longitude/altitude.
  std::optional<LocalFrame> local_frame;
  std::vector<Eigen::Vector3d> ned;
};

// Throws InputError for a missing file, a header without the SDK's columns,
// or no valid row. Malformed rows, NaN/inf, negative sigmas or satellite
// counts, bad utm_zone, invalid latitude/longitude and repeated or backward
// timestamps are problems (row skipped).
GpsData ReadGps(const std::filesystem::path& gps_csv);

}  // namespace bipm
