#include "robotcar/gps.h"

#include <cmath>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/text_lines.h"

namespace bipm {

GpsData ReadGps(const std::filesystem::path& gps_csv) {
  const std::vector<std::string> numeric = {
      "num_satellites",  "latitude",       "longitude", "altitude", "latitude_sigma",
      "longitude_sigma", "altitude_sigma", "northing",  "easting",  "down"};
  std::vector<std::string> columns = {"timestamp", "utm_zone"};
  columns.insert(columns.end(), numeric.begin(), numeric.end());
  CsvReader csv(gps_csv, columns);
  const std::string file = gps_csv.string();
  const size_t timestamp_column = csv.Column("timestamp");
  const size_t zone_column = csv.Column("utm_zone");
  std::vector<size_t> numeric_columns;
  for (const auto& name : numeric) numeric_columns.push_back(csv.Column(name));

  GpsData data;
  std::vector<std::string> fields;
  while (csv.Next(&fields, &data.problems)) {
    const int64_t line = csv.line_number();
    GpsRow row;
    row.line = line;
    if (!ParseInt64(fields[timestamp_column], &row.timestamp) || row.timestamp <= 0) {
      AddProblem(&data.problems, file, line,
                 "timestamp '" + Trim(fields[timestamp_column]) +
                     "' is not a positive integer; row skipped");
      continue;
    }
    double values[10];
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
    if (values[0] < 0 || values[0] > 1000 || values[0] != std::floor(values[0])) {
      AddProblem(&data.problems, file, line,
                 Concat("num_satellites ", values[0], " is not a count; row skipped"));
      continue;
    }
    row.num_satellites = static_cast<int>(values[0]);
    row.latitude = values[1];
    row.longitude = values[2];
    row.altitude = values[3];
    row.latitude_sigma = values[4];
    row.longitude_sigma = values[5];
    row.altitude_sigma = values[6];
    row.northing = values[7];
    row.easting = values[8];
    row.down = values[9];
    if (row.latitude_sigma < 0 || row.longitude_sigma < 0 || row.altitude_sigma < 0) {
      AddProblem(&data.problems, file, line, "negative sigma; row skipped");
      continue;
    }
    const auto zone = ValidateGeodeticRow(
        row.latitude, row.longitude, fields[zone_column], row.timestamp,
        data.rows.empty() ? nullptr : &data.rows.back().timestamp, file, line, &data.problems);
    if (!zone) continue;
    row.zone = *zone;
    data.rows.push_back(row);
  }
  if (data.rows.empty()) throw InputError(file, "no valid GPS rows");
  const auto& first = data.rows.front();
  data.local_frame.emplace(first.latitude, first.longitude, first.altitude);
  data.ned.reserve(data.rows.size());
  for (const auto& row : data.rows) {
    data.ned.push_back(data.local_frame->Ned(row.latitude, row.longitude, row.altitude));
  }
  return data;
}

}  // namespace bipm
