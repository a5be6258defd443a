// `bipm calibrate`: refines the road plane (height, pitch, roll of the
// vehicle frame above the road, optionally the camera's yaw offset) of a
// calibration file from a traversal's own images and VO. The runner: reads
// the traversal, picks and loads the frame pairs, calls lib/calib's
// AlignRoadPlane (calib/photometric.h) and writes the outputs.
//
// Outputs (all written atomically, and only when the estimate is trustworthy):
//   REFINED.yaml           the calibration file, same format (lib/bev), with a
//                          comment block: traversal, frames, costs, std devs
//   REFINED.report.yaml    costs before/after, per-parameter change, std devs,
//                          per-level summary, frame pairs, the options used
//   REFINED.overlay.png    red/cyan BEV overlay of one pair (red = frame j,
//                          cyan = frame k warped to j), before | after
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "bev/calibration.h"
#include "calib/photometric.h"

namespace bipm {

struct CalibrateOptions {
  std::filesystem::path traversal;    // traversal root (required)
  std::filesystem::path calibration;  // initial calibration file (required)
  std::filesystem::path output;       // refined calibration file to write (required)
  // Models directory override ("" = the calibration's models_dir, else
  // <traversal>/models).
  std::filesystem::path models_dir;
  // Report and overlay paths; "" = <output without .yaml>.report.yaml / .overlay.png.
  std::filesystem::path report;
  std::filesystem::path overlay;
  // Number of frame pairs (reference frames, spread evenly over the range). Default 20.
  int frames = 20;
  // Time range (microseconds, inclusive); 0 = the traversal's first / last frame.
  int64_t start = 0;
  int64_t end = 0;
  // Frame pairing: the later frame is the first whose VO distance from the
  // reference reaches target_baseline; pairs outside [min, max] are skipped.
  // Defaults 1.0, 2.0, 3.0 m.
  double min_baseline = 1.0;
  double target_baseline = 2.0;
  double max_baseline = 3.0;
  // Pairs that turn more than this between their frames are skipped. Default 10 deg.
  double max_rotation_deg = 10.0;
  // Also estimate the camera's yaw offset (applied to camera.vehicle_from_camera). Default false.
  bool estimate_yaw = false;
  // Ceres and loader threads; 0 = the global --threads value. Default 0.
  int threads = 0;
  // Write the overlay image. Default true.
  bool write_overlay = true;
  // Pyramid levels; 0 = automatic (halve until the coarsest level is >= 80 px wide).
  // The rest of the photometric options (loss, selection, thresholds) as documented
  // in photometric.h; pyramid_levels, threads and estimate_yaw there are overridden.
  int pyramid_levels = 0;
  PhotometricOptions photometric;

  // Throws Error naming the bad field.
  void Validate() const;
  std::filesystem::path ReportPath() const;
  std::filesystem::path OverlayPath() const;
};

struct CalibrateResult {
  Calibration initial;
  Calibration refined;
  PhotometricResult alignment;
  // (reference, target) timestamps of the pairs used.
  std::vector<std::pair<int64_t, int64_t>> pairs;
  std::filesystem::path output, report, overlay;  // overlay empty when not written
  double seconds = 0;                             // wall time of the whole command
};

// Runs the calibration and writes the outputs. Throws Error (and writes
// nothing) when the data cannot determine the plane: no VO, a stationary
// vehicle, too few frames, no texture, a rank-deficient covariance.
CalibrateResult Calibrate(const CalibrateOptions& options);

// The YAML text of the report (for tests and the CLI).
std::string CalibrateReportYaml(const CalibrateOptions& options, const CalibrateResult& result);

}  // namespace bipm
