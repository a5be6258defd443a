// Ground truth for labels of synthetic traversals (those with gt/ and
// synth.yaml, written by `bipm synth`): the true BEV of a frame's grid and its
// road-marking mask, so that evaluation can score IPM, generator and label.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>

#include "bev/calibration.h"

namespace bipm {

class GroundTruthSource {
 public:
  virtual ~GroundTruthSource() = default;
  // The true BEV (CV_8UC3 BGR) and marking mask (CV_8UC1, 255 = paint) of the
  // frame at `timestamp`, on calib.grid placed by the TRUE road plane (so a
  // wrong calibration shows up as a worse label). Thread safe.
  virtual void Render(int64_t timestamp, const Calibration& calib, int supersample, cv::Mat* bev,
                      cv::Mat* marks) const = 0;
};

// nullptr when the traversal has no ground truth (no gt/ or synth.yaml).
std::unique_ptr<GroundTruthSource> OpenGroundTruth(const std::filesystem::path& traversal_root);

}  // namespace bipm
