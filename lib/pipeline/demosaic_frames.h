// `bipm demosaic`: the demosaiced (raw, not undistorted) colour images of a
// traversal's frames with the calibration's method, and the time it takes;
// what scripts/bench/demosaic.sh compares with the synthetic truth.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "core/option_fields.h"
#include "robotcar/image.h"

namespace bipm {

namespace fs = std::filesystem;

struct DemosaicFramesOptions {
  fs::path traversal;                  // required: the RobotCar traversal directory
  fs::path calibration;                // required: camera.dir, bayer, demosaic, size
  std::vector<std::string> overrides;  // key=value on the calibration, in order
  std::string method;                  // ParseDemosaicMethod's names; "" = the calibration's
  fs::path out;                        // "" = only time; else out/<timestamp>.png (BGR)
  int every = 1;                       // every N-th frame
  int repeats = 1;                     // demosaic each frame this many times (timing)

  // The one list of the fields (core/option_fields.h): the CLI and Validate.
  // The stage writes no YAML; kOutput marks what changes an image's bytes.
  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kRecord = FieldRole::kRecord, kRun = FieldRole::kRun;
    visit(Field("traversal", traversal, "RobotCar traversal directory")
              .Flag("traversal")
              .Required()
              .Role(kRecord));
    visit(Field("calibration", calibration, "Calibration YAML (camera.dir, bayer, demosaic, size)")
              .Flag("--calib")
              .Required()
              .Role(kRecord));
    visit(Field("method", method,
                "bilinear|vng|edge-aware|malvar (default: the calibration's camera.demosaic)")
              .Check([](const std::string& m) {
                if (!m.empty()) ParseDemosaicMethod(m);
              }));
    visit(Field("overrides", overrides, "Override one calibration value, key=value (repeatable)")
              .Flag("--set"));
    visit(Field("out", out, "Write <out>/<timestamp>.png (BGR); default: only time").Role(kRun));
    visit(Field("every", every, "Use every N-th frame").Role(kRecord).Range(1, 1e9));
    visit(Field("repeats", repeats, "Demosaic each frame N times for the timing (1..1000)")
              .Role(kRun)
              .Range(1, 1000));
  }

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
