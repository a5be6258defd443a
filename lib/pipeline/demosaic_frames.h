// `bipm demosaic`: the demosaiced (raw, not undistorted) colour images of a
// traversal's frames with the calibration's method, and the time it takes;
// what scripts/bench/demosaic.sh compares with the synthetic truth.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "robotcar/image.h"

namespace bipm {

namespace fs = std::filesystem;

struct DemosaicFramesOptions {
  fs::path traversal;                    // required: the RobotCar traversal directory
  fs::path calibration;                  // required: camera.dir, bayer, demosaic, size
  std::vector<std::string> overrides;    // --set key=value on the calibration, in order
  std::optional<DemosaicMethod> method;  // default: the calibration's camera.demosaic
  fs::path out;                          // "" = only time; else out/<timestamp>.png (BGR)
  int every = 1;                         // every N-th frame (>= 1)
  int repeats = 1;                       // demosaic each frame this many times (timing)
  // Throws Error naming the bad field.
  void Validate() const;
};

struct DemosaicFramesSummary {
  DemosaicMethod method = kDefaultDemosaicMethod;
  std::string bayer;  // the pattern used
  int width = 0, height = 0;
  int frames = 0;                     // demosaiced (and written)
  std::vector<std::string> failures;  // frames that could not be read
  // Sequential, one thread: mean per frame.
  double decode_ms = 0;    // PNG read + decode of the mosaic
  double demosaic_ms = 0;  // DemosaicBayer alone (mean over repeats)
  std::string ToString() const;
};

DemosaicFramesSummary DemosaicFrames(const DemosaicFramesOptions& options);

}  // namespace bipm
