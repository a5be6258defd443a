#include "robotcar/ins.h"

#include <cmath>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/text_lines.h"

namespace bipm {
namespace {
// Beyond this the northing/easting columns do not describe the same point as
// latitude/longitude (wrong zone column, swapped columns).
constexpr double kUtmMismatchMetres = 50.0;
}  // namespace

InsData ReadIns(const std::filesystem::path& ins_csv, const Pose& vehicle_from_ins) {
  const std::vector<std::string> numeric = {
      "latitude",       "longitude",     "altitude",      "northing", "easting", "down",
      "velocity_north", "velocity_east", "velocity_down", "roll",     "pitch",   "yaw"};
  std::vector<std::string> columns = {"timestamp", "ins_status", "utm_zone"};
  columns.insert(columns.end(), numeric.begin(), numeric.end());
  CsvReader csv(ins_csv, columns);
  const std::string file = ins_csv.string();
  const size_t timestamp_column = csv.Column("timestamp");
  const size_t status_column = csv.Column("ins_status");
  const size_t zone_column = csv.Column("utm_zone");
  std::vector<size_t> numeric_columns;
  for (const auto& name : numeric) numeric_columns.push_back(csv.Column(name));

  InsData data;
  std::vector<std::string> fields;
  size_t mismatched = 0;
  int64_t first_mismatch_line = 0;
  double first_mismatch_metres = 0;
  std::optional<UtmZone> last_zone;
  while (csv.Next(&fields, &data.problems)) {
    const int64_t line = csv.line_number();
    InsRow row;
    row.line = line;
    if (!ParseInt64(fields[timestamp_column], &row.timestamp) || row.timestamp <= 0) {
      AddProblem(&data.problems, file, line,
                 "timestamp '" + Trim(fields[timestamp_column]) +
                     "' is not a positive integer; row skipped");
      continue;
    }
    row.status = Trim(fields[status_column]);
    double values[12];
    bool ok = true;
    for (size_t i = 0; i < numeric.size() && ok; ++i) {
      if (!ParseDouble(fields[numeric_columns[i]], &values[i])) {
        AddProblem(&data.problems, file, line,
                   "field '" + numeric[i] + "' is not a finite number ('" +
                       Trim(fields[numeric_columns[i]]) + "'); row skipped");
        ok = false;
      }
    }
    if (!ok) continue;
    row.latitude = values[0];
    row.longitude = values[1];
    row.altitude = values[2];
    row.northing = values[3];
    row.easting = values[4];
    row.down = values[5];
    row.velocity_north = values[6];
    row.velocity_east = values[7];
    row.velocity_down = values[8];
    row.roll = values[9];
    row.pitch = values[10];
    row.yaw = values[11];
    const auto zone = ValidateGeodeticRow(
        row.latitude, row.longitude, fields[zone_column], row.timestamp,
        data.rows.empty() ? nullptr : &data.rows.back().timestamp, file, line, &data.problems);
    if (!zone) continue;
    row.zone = *zone;
    if (const auto check = GeodeticToUtm(row.latitude, row.longitude, row.zone)) {
      const double metres =
          std::hypot(check->northing - row.northing, check->easting - row.easting);
      if (metres > kUtmMismatchMetres) {
        if (mismatched++ == 0) {
          first_mismatch_line = line;
          first_mismatch_metres = metres;
        }
      }
    }
    if (data.rows.empty()) data.zone = row.zone;
    if (last_zone &&
        (last_zone->zone != row.zone.zone || last_zone->northern != row.zone.northern)) {
      AddProblem(&data.problems, file, line,
                 "utm_zone changes from " + last_zone->ToString() + " to " + row.zone.ToString() +
                     "; positions re-projected from latitude/longitude into zone " +
                     data.zone.ToString());
    }
    last_zone = row.zone;
    if (row.zone.zone != data.zone.zone || row.zone.northern != data.zone.northern) {
      const auto projected = GeodeticToUtm(row.latitude, row.longitude, data.zone);
      if (!projected) {
        AddProblem(
            &data.problems, file, line,
            "cannot re-project this row into zone " + data.zone.ToString() + "; row skipped");
        continue;
      }
      row.northing = projected->northing;
      row.easting = projected->easting;
    }
    if (row.status != "INS_SOLUTION_GOOD") ++data.rows_not_good;
    data.rows.push_back(row);
  }
  if (data.rows.empty()) throw InputError(file, "no valid INS rows");
  if (mismatched > 0) {
    AddProblem(
        &data.problems, file, first_mismatch_line,
        Concat("northing/easting disagree with latitude/longitude by ", first_mismatch_metres,
               " m (", mismatched, " rows in all); check the utm_zone column"));
  }
  const Pose ins_from_vehicle = vehicle_from_ins.inverse();
  std::vector<int64_t> times;
  std::vector<Pose> utm_from_vehicle;
  times.reserve(data.rows.size());
  utm_from_vehicle.reserve(data.rows.size());
  for (const auto& row : data.rows) {
    times.push_back(row.timestamp);
    utm_from_vehicle.push_back(
        PoseFromXyzRpy(row.northing, row.easting, row.down, row.roll, row.pitch, row.yaw) *
        ins_from_vehicle);
  }
  data.utm_from_world = utm_from_vehicle.front();
  const Pose world_from_utm = data.utm_from_world.inverse();
  for (auto& pose : utm_from_vehicle) pose = world_from_utm * pose;
  data.trajectory = Trajectory(std::move(times), std::move(utm_from_vehicle));
  const auto& first = data.rows.front();
  data.local_frame.emplace(first.latitude, first.longitude, first.altitude);
  return data;
}

}  // namespace bipm
