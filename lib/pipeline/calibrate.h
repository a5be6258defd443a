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
  // Number of frame pairs (reference frames, spread evenly over the range).
  int frames = 20;
  // Time range (microseconds, inclusive); 0 = the traversal's first / last frame.
  int64_t start = 0;
  int64_t end = 0;
  // Frame pairing: the later frame is the first whose VO distance from the
  // reference reaches target_baseline; pairs outside [min, max] are skipped.
  double min_baseline = 1.0;
  double target_baseline = 2.0;
  double max_baseline = 3.0;
  // Pairs that turn more than this between their frames are skipped.
  double max_rotation_deg = 10.0;
  // Also estimate the camera's yaw offset (applied to camera.vehicle_from_camera).
  bool estimate_yaw = false;
  // Ceres and loader threads; 0 = the global --threads value.
  int threads = 0;
  bool write_overlay = true;  // write the overlay image
  // Pyramid levels; 0 = automatic (halve until the coarsest level is >= 80 px wide).
  // The rest of the photometric options (loss, selection, thresholds) as documented
  // in photometric.h; pyramid_levels, threads and estimate_yaw there are overridden.
  int pyramid_levels = 0;
  PhotometricOptions photometric;

  // The one list of the fields (core/option_fields.h): the CLI, Validate and
  // the options block of the report. The paths are recorded at the report's
  // top under names of their own, so they are not in the block (kRun).
  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kPath = FieldRole::kRun;
    visit(
        Field("traversal", traversal, "Traversal directory (stereo.timestamps, images, vo/vo.csv)")
            .Flag("TRAVERSAL")
            .Required()
            .Role(kPath));
    visit(Field("calibration", calibration, "Initial calibration file (YAML, lib/bev format)")
              .Flag("--calib")
              .Required()
              .Role(kPath));
    visit(Field("output", output, "Refined calibration file to write")
              .Flag("--out")
              .Required()
              .Role(kPath));
    visit(Field("models_dir", models_dir,
                "Camera models directory (default: the calibration's, else <traversal>/models)")
              .Role(kPath));
    visit(Field("frames", frames, "Number of frame pairs, spread over the range").Range(1, 10000));
    visit(Field("start", start, "First timestamp (microseconds; 0 = traversal start)")
              .Range(0, 9e18));
    visit(Field("end", end, "Last timestamp (microseconds; 0 = traversal end)").Range(0, 9e18));
    visit(Field("min_baseline", min_baseline, "Shortest accepted pair distance, m")
              .OpenRange(0, 1e6));
    visit(Field("target_baseline", target_baseline,
                "VO distance between the frames of a pair, metres")
              .Flag("--baseline")
              .OpenRange(0, 1e6));
    visit(
        Field("max_baseline", max_baseline, "Longest accepted pair distance, m").OpenRange(0, 1e6));
    visit(Field("max_rotation_deg", max_rotation_deg,
                "Skip pairs that turn more than this between their frames, degrees")
              .OpenRange(0, 90));
    visit(Field("estimate_yaw", estimate_yaw,
                "Also estimate the camera's yaw offset about the vehicle z axis"));
    visit(Field("pyramid_levels", pyramid_levels,
                "Image pyramid levels (0 = automatic: coarsest level >= 80 px wide)")
              .Flag("--levels")
              .Range(0, 6));
    // The photometric fields but those set from the ones above.
    photometric.VisitFields([&visit](const auto& f) {
      const std::string key = f.key;
      if (key != "pyramid_levels" && key != "threads" && key != "estimate_yaw") visit(f);
    });
    visit(Field("report", report, "Report path (default <out>.report.yaml)").Role(kPath));
    visit(Field("overlay", overlay, "Overlay image path (default <out>.overlay.png)").Role(kPath));
    visit(Field("write_overlay", write_overlay, "Write the overlay image")
              .Flag("--no-overlay")
              .Role(FieldRole::kRun));
    // The global --threads sets it on the command line.
    visit(Field("threads", threads, "Ceres and loader threads (0 = the global --threads)")
              .Flag("-")
              .Role(FieldRole::kRun)
              .Range(0, 1024));
  }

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
  // The options as run (what the report records): pyramid_levels and the
  // photometric options resolved.
  CalibrateOptions options;
  double seconds = 0;  // wall time of the whole command
};

// Runs the calibration and writes the outputs. Throws Error (and writes
// nothing) when the data cannot determine the plane: no VO, a stationary
// vehicle, too few frames, no texture, a rank-deficient covariance.
CalibrateResult Calibrate(const CalibrateOptions& options);

// The YAML text of the report (for tests and the CLI).
std::string CalibrateReportYaml(const CalibrateOptions& options, const CalibrateResult& result);

}  // namespace bipm
