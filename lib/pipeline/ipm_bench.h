// `bipm ipm --bench`: the per-frame costs of the IPM (decode + demosaic,
// anti-aliased and point sampling, the SDK-style undistort + warp, one pair
// map as label stitching asks for it), sequential on one thread. Writes
// nothing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "bev/calibration.h"
#include "bev/rig.h"
#include "bev/sampling_map.h"
#include "pipeline/ipm.h"
#include "robotcar/traversal.h"

namespace bipm {

// What RunIpm has opened and built before it times.
struct IpmBenchSetup {
  const Rig& rig;
  const Calibration& calib;
  const BevMapOptions& sampling;
  const BevMapper& mapper;
  const BevSamplingMap& map;  // mapper.Map() with `sampling`
  const Traversal& traversal;
  const CameraStream& stream;
  const std::vector<int64_t>& frames;  // the selected frames; [begin, end) are timed
  size_t begin, end;
};

// Fills summary's bench figures (decode_ms, ipm_ms, point_ipm_ms,
// undistort_warp_ms, map_pair_ms) and failures; frames_written = 0.
// summary->image_from_bev must be set.
void BenchIpm(const IpmBenchSetup& setup, IpmSummary* summary);

}  // namespace bipm
