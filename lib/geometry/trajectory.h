// A time-indexed sequence of absolute poses (world_from_vehicle at each
// timestamp) with real-fraction interpolation. Timestamps outside the covered
// range are "unavailable" (std::nullopt), never extrapolated.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "geometry/pose.h"

namespace bipm {

class Trajectory {
 public:
  Trajectory() = default;
  // Timestamps must be strictly increasing; throws Error otherwise.
  Trajectory(std::vector<int64_t> timestamps, std::vector<Pose> world_from_vehicle);

  bool empty() const { return timestamps_.empty(); }
  size_t size() const { return timestamps_.size(); }
  int64_t start_time() const { return timestamps_.front(); }
  int64_t end_time() const { return timestamps_.back(); }
  const std::vector<int64_t>& timestamps() const { return timestamps_; }
  const std::vector<Pose>& poses() const { return poses_; }
  bool Covers(int64_t timestamp) const;

  // world_from_vehicle at `timestamp`; nullopt outside [start, end].
  std::optional<Pose> At(int64_t timestamp) const;
  // vehicle_i_from_vehicle_j: maps points in the vehicle frame at time j to
  // the vehicle frame at time i. nullopt if either time is not covered.
  std::optional<Pose> Relative(int64_t time_i, int64_t time_j) const;

 private:
  std::vector<int64_t> timestamps_;
  std::vector<Pose> poses_;
};

}  // namespace bipm
