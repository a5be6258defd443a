// gps/ins.csv: the INS solution (NovAtel), one row per sample (~50 Hz).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "geometry/trajectory.h"
#include "robotcar/geo.h"
#include "robotcar/problems.h"

namespace bipm {

struct InsRow {
  int64_t timestamp = 0;
  std::string status;                                // ins_status, e.g. INS_SOLUTION_GOOD
  double latitude = 0, longitude = 0, altitude = 0;  // degrees, metres
  // UTM metres in `zone`; after reading, rows from another zone than the
  // first row's are re-projected into the first row's zone.
  double northing = 0, easting = 0, down = 0;
  UtmZone zone;  // as written in the row
  double velocity_north = 0, velocity_east = 0, velocity_down = 0;
  double roll = 0, pitch = 0, yaw = 0;  // radians
  int64_t line = 0;
};

struct InsData {
  std::vector<InsRow> rows;
  std::vector<Problem> problems;
  UtmZone zone;  // the first row's zone; every row's northing/easting is in it
  // world_from_vehicle, world = the vehicle frame at the first row. The SDK's
  // pose of row k is utm_from_ins_k = PoseFromXyzRpy(northing, easting, down,
  // roll, pitch, yaw); vehicle poses are utm_from_ins_k * ins_from_vehicle.
  Trajectory trajectory;
  // UTM (north, east, down axes) from world: utm_from_vehicle at the first row.
  Pose utm_from_world = Pose::Identity();
  // Metric frame at the first row's latitude/longitude/altitude.
  std::optional<LocalFrame> local_frame;
  // Rows whose ins_status is not INS_SOLUTION_GOOD (kept, counted).
  size_t rows_not_good = 0;
};

// vehicle_from_ins: ReadExtrinsics(extrinsics/ins.txt); identity gives the
// poses of the INS itself. Throws InputError for a missing file, a header
// without the SDK's columns, or no valid row. Malformed rows, NaN/inf, bad
// utm_zone, invalid latitude/longitude and repeated or backward timestamps
// are problems (row skipped); a zone change and northing/easting that
// disagree with latitude/longitude by more than 50 m are reported.
InsData ReadIns(const std::filesystem::path& ins_csv, const Pose& vehicle_from_ins);

}  // namespace bipm
