#include "robotcar/ins.h"

#include <cmath>
#include <iterator>
#include <string>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/text_lines.h"

namespace bipm {
namespace {
// Beyond this the northing/easting columns do not describe the same point as
// latitude/longitude (wrong zone column, swapped columns).
constexpr double kUtmMismatchMetres = 50.0;
}  // namespace

namespace {

// The numeric columns of ins.csv and the InsRow field each one fills.
struct InsNumericColumn {
  const char* name;
  double InsRow::*field;
};
constexpr InsNumericColumn kInsNumericColumns[] = {
    {"latitude", &InsRow::latitude},
    {"longitude", &InsRow::longitude},
    {"altitude", &InsRow::altitude},
    {"northing", &InsRow::northing},
    {"easting", &InsRow::easting},
    {"down", &InsRow::down},
    {"velocity_north", &InsRow::velocity_north},
    {"velocity_east", &InsRow::velocity_east},
    {"velocity_down", &InsRow::velocity_down},
    {"roll", &InsRow::roll},
    {"pitch", &InsRow::pitch},
    {"yaw", &InsRow::yaw},
};

// Where the columns of ins.csv are.
struct InsColumns {
  size_t timestamp, status, zone;
  std::vector<size_t> numeric;  // kInsNumericColumns order
};

// Timestamp, status and the numeric fields of one row; false (with a
// problem naming the line) when one does not parse.
bool ParseInsRow(const std::vector<std::string>& fields, const InsColumns& columns,
                 const std::string& file, int64_t line, InsRow* row,
                 std::vector<Problem>* problems) {
  row->line = line;
  if (!ParseInt64(fields[columns.timestamp], &row->timestamp) || row->timestamp <= 0) {
    AddProblem(problems, file, line,
               "timestamp '" + Trim(fields[columns.timestamp]) +
                   "' is not a positive integer; row skipped");
    return false;
  }
  row->status = Trim(fields[columns.status]);
  for (size_t i = 0; i < std::size(kInsNumericColumns); ++i) {
    const InsNumericColumn& column = kInsNumericColumns[i];
    if (!ParseDouble(fields[columns.numeric[i]], &(row->*column.field))) {
      AddProblem(problems, file, line,
                 std::string("field '") + column.name + "' is not a finite number ('" +
                     Trim(fields[columns.numeric[i]]) + "'); row skipped");
      return false;
    }
  }
  return true;
}

// Rows whose northing/easting disagree with their latitude/longitude: one
// problem for all of them, at the first.
struct UtmMismatch {
  size_t rows = 0;
  int64_t first_line = 0;
  double first_metres = 0;
  void Check(const InsRow& row) {
    if (const auto check = GeodeticToUtm(row.latitude, row.longitude, row.zone)) {
      const double metres =
          std::hypot(check->northing - row.northing, check->easting - row.easting);
      if (metres > kUtmMismatchMetres && rows++ == 0) {
        first_line = row.line;
        first_metres = metres;
      }
    }
  }
  void Report(const std::string& file, std::vector<Problem>* problems) const {
    if (rows == 0) return;
    AddProblem(problems, file, first_line,
               Concat("northing/easting disagree with latitude/longitude by ", first_metres, " m (",
                      rows, " rows in all); check the utm_zone column"));
  }
};

// A row in another UTM zone than the first row's is re-projected into that
// zone (reported where the zone changes); false when it cannot be.
bool IntoDataZone(const std::string& file, std::optional<UtmZone>* last_zone, InsRow* row,
                  InsData* data) {
  if (data->rows.empty()) data->zone = row->zone;
  if (*last_zone &&
      ((*last_zone)->zone != row->zone.zone || (*last_zone)->northern != row->zone.northern)) {
    AddProblem(&data->problems, file, row->line,
               "utm_zone changes from " + (*last_zone)->ToString() + " to " + row->zone.ToString() +
                   "; positions re-projected from latitude/longitude " + "into zone " +
                   data->zone.ToString());
  }
  *last_zone = row->zone;
  if (row->zone.zone != data->zone.zone || row->zone.northern != data->zone.northern) {
    const auto projected = GeodeticToUtm(row->latitude, row->longitude, data->zone);
    if (!projected) {
      AddProblem(&data->problems, file, row->line,
                 "cannot re-project this row into zone " + data->zone.ToString() + "; row skipped");
      return false;
    }
    row->northing = projected->northing;
    row->easting = projected->easting;
  }
  return true;
}

// The vehicle's trajectory, relative to the first row's pose, and the local frame.
void BuildInsTrajectory(const Pose& vehicle_from_ins, InsData* data) {
  const Pose ins_from_vehicle = vehicle_from_ins.inverse();
  std::vector<int64_t> times;
  std::vector<Pose> utm_from_vehicle;
  times.reserve(data->rows.size());
  utm_from_vehicle.reserve(data->rows.size());
  for (const auto& row : data->rows) {
    times.push_back(row.timestamp);
    utm_from_vehicle.push_back(
        PoseFromXyzRpy(row.northing, row.easting, row.down, row.roll, row.pitch, row.yaw) *
        ins_from_vehicle);
  }
  data->utm_from_world = utm_from_vehicle.front();
  const Pose world_from_utm = data->utm_from_world.inverse();
  for (auto& pose : utm_from_vehicle) pose = world_from_utm * pose;
  data->trajectory = Trajectory(std::move(times), std::move(utm_from_vehicle));
  const auto& first = data->rows.front();
  data->local_frame.emplace(first.latitude, first.longitude, first.altitude);
}

}  // namespace

InsData ReadIns(const std::filesystem::path& ins_csv, const Pose& vehicle_from_ins) {
  std::vector<std::string> names = {"timestamp", "ins_status", "utm_zone"};
  for (const InsNumericColumn& column : kInsNumericColumns) names.emplace_back(column.name);
  CsvReader csv(ins_csv, names);
  const std::string file = ins_csv.string();
  InsColumns columns{csv.Column("timestamp"), csv.Column("ins_status"), csv.Column("utm_zone"), {}};
  for (const InsNumericColumn& column : kInsNumericColumns)
    columns.numeric.push_back(csv.Column(column.name));

  InsData data;
  std::vector<std::string> fields;
  UtmMismatch mismatch;
  std::optional<UtmZone> last_zone;
  while (csv.Next(&fields, &data.problems)) {
    InsRow row;
    if (!ParseInsRow(fields, columns, file, csv.line_number(), &row, &data.problems)) continue;
    const auto zone = ValidateGeodeticRow(
        row.latitude, row.longitude, fields[columns.zone], row.timestamp,
        data.rows.empty() ? nullptr : &data.rows.back().timestamp, file, row.line, &data.problems);
    if (!zone) continue;
    row.zone = *zone;
    mismatch.Check(row);
    if (!IntoDataZone(file, &last_zone, &row, &data)) continue;
    if (row.status != "INS_SOLUTION_GOOD") ++data.rows_not_good;
    data.rows.push_back(row);
  }
  if (data.rows.empty()) throw InputError(file, "no valid INS rows");
  mismatch.Report(file, &data.problems);
  BuildInsTrajectory(vehicle_from_ins, &data);
  return data;
}

}  // namespace bipm
