#include "robotcar/vo.h"

#include <algorithm>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/text_lines.h"

namespace bipm {

bool VoData::Continuous(int64_t t0, int64_t t1) const {
  if (!trajectory.Covers(t0) || !trajectory.Covers(t1)) return false;
  const int64_t lo = std::min(t0, t1), hi = std::max(t0, t1);
  for (size_t index : break_rows) {
    // The unknown motion of a break row spans (previous source, its source].
    const int64_t end = rows[index].source_timestamp;
    const int64_t begin = index > 0 ? rows[index - 1].source_timestamp : end;
    if (end > lo && begin < hi) return false;
  }
  return true;
}

VoData ReadVo(const std::filesystem::path& vo_csv) {
  const std::vector<std::string> columns = {
      "source_timestamp", "destination_timestamp", "x", "y", "z", "roll", "pitch", "yaw"};
  CsvReader csv(vo_csv, columns);
  std::vector<size_t> index;
  for (const auto& name : columns) index.push_back(csv.Column(name));
  const std::string file = vo_csv.string();

  VoData data;
  std::vector<int64_t> times;
  std::vector<Pose> poses;
  std::vector<std::string> fields;
  while (csv.Next(&fields, &data.problems)) {
    const int64_t line = csv.line_number();
    VoRow row{};
    row.line = line;
    bool ok = ParseInt64(fields[index[0]], &row.source_timestamp) &&
              ParseInt64(fields[index[1]], &row.destination_timestamp);
    if (!ok) {
      AddProblem(&data.problems, file, line, "timestamps are not integers; row skipped");
      continue;
    }
    for (int i = 0; i < 6 && ok; ++i) {
      if (!ParseDouble(fields[index[2 + i]], &row.xyzrpy[i])) {
        AddProblem(&data.problems, file, line,
                   "field '" + columns[2 + i] + "' is not a finite number ('" +
                       Trim(fields[index[2 + i]]) + "'); row skipped");
        ok = false;
      }
    }
    if (!ok) continue;
    if (row.source_timestamp <= row.destination_timestamp) {
      AddProblem(&data.problems, file, line,
                 Concat("source_timestamp ", row.source_timestamp,
                        " is not newer than destination_timestamp ", row.destination_timestamp,
                        "; row skipped"));
      continue;
    }
    if (!data.rows.empty() && row.source_timestamp <= data.rows.back().source_timestamp) {
      AddProblem(&data.problems, file, line,
                 Concat("source_timestamp ", row.source_timestamp,
                        row.source_timestamp == data.rows.back().source_timestamp
                            ? " repeats the previous row"
                            : " is earlier than the previous row's",
                        " (not monotonic); row skipped"));
      continue;
    }
    if (data.rows.empty()) {
      times.push_back(row.destination_timestamp);
      poses.push_back(Pose::Identity());
    } else if (row.destination_timestamp != data.rows.back().source_timestamp) {
      data.break_rows.push_back(data.rows.size());
      AddProblem(&data.problems, file, line,
                 Concat("VO chain break: destination_timestamp ", row.destination_timestamp,
                        " is not the previous row's source_timestamp ",
                        data.rows.back().source_timestamp));
    }
    times.push_back(row.source_timestamp);
    poses.push_back(poses.back() * PoseFromXyzRpy(row.xyzrpy));
    data.rows.push_back(row);
  }
  if (data.rows.empty()) throw InputError(file, "no valid VO rows");
  data.trajectory = Trajectory(std::move(times), std::move(poses));
  return data;
}

}  // namespace bipm
