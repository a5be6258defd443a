#include "calib/frame_pairs.h"

#include <Eigen/Geometry>
#include <cmath>
#include <optional>

namespace bipm {
namespace {

constexpr double kDeg = M_PI / 180.0;
// A pair's later frame is looked for at most this far ahead.
constexpr int64_t kMaxPairGapMicros = 10'000'000;

}  // namespace

std::vector<FramePairChoice> ChooseFramePairs(const std::vector<int64_t>& ts, const VoData& vo,
                                              const FramePairSelection& selection) {
  std::vector<FramePairChoice> valid;
  const double max_rotation = selection.max_rotation_deg * kDeg;
  for (size_t i = 0; i < ts.size(); ++i) {
    std::optional<size_t> chosen;
    double previous_distance = 0;
    for (size_t j = i + 1; j < ts.size() && ts[j] - ts[i] <= kMaxPairGapMicros; ++j) {
      const auto relative = vo.trajectory.Relative(ts[j], ts[i]);
      if (!relative) break;
      const double distance = relative->translation().norm();
      if (distance >= selection.target_baseline) {
        if (distance <= selection.max_baseline) {
          chosen = j;
        } else if (j > i + 1 && previous_distance >= selection.min_baseline) {
          chosen = j - 1;
        }
        break;
      }
      previous_distance = distance;
    }
    if (!chosen || !vo.Continuous(ts[i], ts[*chosen])) continue;
    const auto relative = vo.trajectory.Relative(ts[*chosen], ts[i]);
    if (Eigen::AngleAxisd(relative->linear()).angle() > max_rotation) continue;
    valid.push_back({i, *chosen});
  }
  if (static_cast<int>(valid.size()) <= selection.frames) return valid;
  std::vector<FramePairChoice> spread;
  for (int m = 0; m < selection.frames; ++m) {
    spread.push_back(valid[static_cast<size_t>((m + 0.5) * valid.size() / selection.frames)]);
  }
  return spread;
}

}  // namespace bipm
