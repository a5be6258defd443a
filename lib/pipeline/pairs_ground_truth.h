// Ground truth for labels of synthetic traversals (those with gt/ and
// synth.yaml, written by `bipm synth`): the true BEV of a frame's grid and its
// road-marking mask, so that evaluation can score IPM, generator and label,
// and the exact share of a label's views that see each cell free of moving objects.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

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
  // Exact free share of the label's cells over its candidate views: for each
  // cell of calib.grid placed by the TRUE road plane under the frame at
  // `label_timestamp`, among the views (frames at `view_timestamps`, true
  // poses and objects at their times) that SEE the cell's road point (in
  // front of the camera, inside the raw image, not behind the ego bonnet),
  // the share whose ray to it meets no moving object's box. *share: CV_8UC1,
  // round(255 * share), 0 where no view sees the cell; *views (optional):
  // CV_8UC1, the number of seeing views clamped to 255. The camera and bonnet
  // are the traversal's true ones; calib only gives the grid. Thread safe.
  virtual void RenderFreeShare(int64_t label_timestamp, const std::vector<int64_t>& view_timestamps,
                               const Calibration& calib, cv::Mat* share,
                               cv::Mat* views = nullptr) const = 0;
};

// nullptr when the traversal has no ground truth (no gt/ or synth.yaml).
std::unique_ptr<GroundTruthSource> OpenGroundTruth(const std::filesystem::path& traversal_root);

}  // namespace bipm
