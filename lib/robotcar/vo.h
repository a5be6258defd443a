// vo/vo.csv: relative poses between consecutive stereo frames, chained as the
// SDK chains them.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "geometry/trajectory.h"
#include "robotcar/problems.h"

namespace bipm {

struct VoRow {
  int64_t source_timestamp;       // the newer frame
  int64_t destination_timestamp;  // the older frame
  // vehicle_{destination}_from_vehicle_{source} as x y z roll pitch yaw.
  std::array<double, 6> xyzrpy;
  int64_t line;  // 1-based line in vo.csv
};

struct VoData {
  std::vector<VoRow> rows;        // the rows kept, in file order
  std::vector<Problem> problems;  // skipped rows and chain breaks
  // Indices into `rows` of rows whose destination is not the previous kept
  // row's source. The chain continues through a break as in the SDK, but the
  // motion across it is unknown: use Continuous() before trusting a relative
  // pose that spans one.
  std::vector<size_t> break_rows;
  // world_from_vehicle; world = the vehicle frame at the first row's
  // destination timestamp (identity there), then one pose per row at its
  // source timestamp: abs_k = abs_{k-1} * PoseFromXyzRpy(row_k).
  Trajectory trajectory;

  // True when no chain break lies in (min(t0,t1), max(t0,t1)] and both times
  // are covered by the trajectory.
  bool Continuous(int64_t t0, int64_t t1) const;
};

// Throws InputError for a missing file or a header without the SDK's columns
// (source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw). Malformed
// rows, NaN/inf, rows whose source is not newer than their destination, and
// source timestamps that repeat or go backwards are problems (row skipped).
VoData ReadVo(const std::filesystem::path& vo_csv);

}  // namespace bipm
