#include "geometry/trajectory.h"

#include <algorithm>

#include "core/error.h"

namespace bipm {

Trajectory::Trajectory(std::vector<int64_t> timestamps, std::vector<Pose> world_from_vehicle)
    : timestamps_(std::move(timestamps)), poses_(std::move(world_from_vehicle)) {
  BIPM_CHECK(timestamps_.size() == poses_.size(), "trajectory: ", timestamps_.size(),
             " timestamps but ", poses_.size(), " poses");
  for (size_t i = 1; i < timestamps_.size(); ++i) {
    BIPM_CHECK(timestamps_[i] > timestamps_[i - 1], "trajectory: timestamps not increasing at ",
               timestamps_[i]);
  }
}

bool Trajectory::Covers(int64_t timestamp) const {
  return !timestamps_.empty() && timestamp >= timestamps_.front() &&
         timestamp <= timestamps_.back();
}

std::optional<Pose> Trajectory::At(int64_t timestamp) const {
  if (!Covers(timestamp)) return std::nullopt;
  const auto upper = std::lower_bound(timestamps_.begin(), timestamps_.end(), timestamp);
  const size_t index = static_cast<size_t>(upper - timestamps_.begin());
  if (timestamps_[index] == timestamp) return poses_[index];
  const int64_t t0 = timestamps_[index - 1];
  const int64_t t1 = timestamps_[index];
  // Real-valued fraction: the SDK's integer division snaps to the earlier pose.
  const double fraction = static_cast<double>(timestamp - t0) / static_cast<double>(t1 - t0);
  return InterpolatePose(poses_[index - 1], poses_[index], fraction);
}

std::optional<Pose> Trajectory::Relative(int64_t time_i, int64_t time_j) const {
  const auto world_from_i = At(time_i);
  const auto world_from_j = At(time_j);
  if (!world_from_i || !world_from_j) return std::nullopt;
  return world_from_i->inverse() * (*world_from_j);
}

}  // namespace bipm
