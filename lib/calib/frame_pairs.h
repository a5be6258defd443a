// The frame pairs of the photometric road-plane alignment (photometric.h),
// chosen from a traversal's VO alone: pairs that moved far enough, straight
// enough and without a VO gap, spread evenly over the candidates.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "robotcar/vo.h"

namespace bipm {

// How pairs are chosen (the fields of `bipm calibrate`'s options).
struct FramePairSelection {
  // At most this many pairs, spread evenly over the valid ones. Default 20.
  int frames = 20;
  // The later frame is the first whose VO distance from the reference
  // reaches target_baseline; pairs outside [min, max] are skipped. Metres.
  double min_baseline = 1.0;
  double target_baseline = 2.0;
  double max_baseline = 3.0;
  // Pairs that turn more than this between their frames are skipped. Degrees.
  double max_rotation_deg = 10.0;
};

struct FramePairChoice {
  size_t reference = 0, target = 0;  // indices into the candidate timestamps
};

// The pairs of `timestamps` (sorted, each covered by vo.trajectory): for each
// reference, the later frame within 10 s per `selection`, with VO
// continuous between the two.
std::vector<FramePairChoice> ChooseFramePairs(const std::vector<int64_t>& timestamps,
                                              const VoData& vo,
                                              const FramePairSelection& selection);

}  // namespace bipm
