// `bipm ipm`: the homography-IPM baseline of every frame of a traversal.
//
// Output directory:
//   ipm/<timestamp>.png    BEV image (BGR), rows x cols of the grid, black where invalid
//   mask/<timestamp>.png   255 where the cell is seen (validity mask), else 0
//   density.png            16-bit, sampling density * 256 (raw pixels per BEV pixel)
//   homographies.csv       timestamp,h00,h01,h02,h10,h11,h12,h20,h21,h22: image_from_bev,
//                          3x3 row-major in OpenCV's convention, mapping BEV pixel
//                          (u = col, v = row, 1) to the UNDISTORTED image pixel
//   ipm.yaml               the validated options, the calibration used, grid size
//
// With --shard K/N a run writes only the images of its block of the frames
// (shard 0 also density.png) and the shard record .shards/K-of-N.txt; `bipm
// merge DIR` checks the shards and writes homographies.csv and ipm.yaml with
// FinalizeIpmOutput, the function an unsharded run ends with (same bytes; see
// pipeline/ipm_shards.h). The pure IPM maths is lib/bev's (homography.h,
// sampling_map.h, sampler.h); this runner composes it with the I/O, and
// --bench times it (pipeline/ipm_bench.h).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "bev/calibration.h"
#include "bev/sampling_map.h"
#include "core/option_fields.h"
#include "core/shard.h"

namespace bipm {

struct IpmOptions {
  fs::path traversal;                  // required unless print_only
  fs::path calibration;                // required
  std::vector<std::string> overrides;  // key=value on the calibration, in order
  fs::path models_dir;                 // "" = calibration's models_dir, else <traversal>/models
  fs::path out;                        // required unless print_only or bench
  std::string camera;                  // "" = the calibration's camera.dir
  int every = 1;                       // every N-th frame
  int64_t start = 0;                   // first timestamp (inclusive); 0 = the first frame
  int64_t end = 0;                     // last timestamp (inclusive); 0 = the last frame
  BevMapOptions sampling;              // anti-aliasing (default on) and validity settings
  bool print_only = false;             // only compute the homography (no frames read)
  bool bench = false;                  // time decode and IPM per frame; writes nothing
  bool progress = true;                // progress bar on stderr (when it is a terminal)
  // --shard K/N: only block K of the selected frames (core/shard.h); then
  // `bipm merge`. Not a field: merged shards give an unsharded run's bytes.
  // Default: not sharded.
  ShardSpec shard;

  // The one list of the fields (core/option_fields.h): the CLI, Validate and
  // the options block of ipm.yaml (whose text the shard digest covers).
  // kOutput: changes a frame's image; kRecord: which frames, from where.
  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kRecord = FieldRole::kRecord, kRun = FieldRole::kRun;
    visit(Field("traversal", traversal, "RobotCar traversal directory")
              .Flag("traversal")
              .Role(kRecord));
    visit(Field("calibration", calibration,
                "Calibration YAML (e.g. calib/robotcar/stereo_centre.yaml)")
              .Flag("--calib")
              .Required()
              .Role(kRecord));
    visit(
        Field("out", out, "Output directory (ipm/, mask/, homographies.csv, ipm.yaml)").Role(kRun));
    visit(Field("overrides", overrides,
                "Override one calibration value, key=value (repeatable), e.g. "
                "road_plane.pitch=-0.05")
              .Flag("--set"));
    visit(Field("models_dir", models_dir,
                "RobotCar SDK models directory (default: the calibration's, else "
                "<traversal>/models)")
              .Role(kRecord));
    visit(Field("camera", camera, "Camera directory (default: the calibration's, stereo/centre)"));
    visit(Field("every", every, "Use every N-th frame").Role(kRecord).Range(1, 1e9));
    visit(Field("start", start, "First timestamp, microseconds (inclusive)")
              .Role(kRecord)
              .Range(0, 9e18));
    visit(Field("end", end, "Last timestamp, microseconds (inclusive; 0 = the last frame)")
              .Role(kRecord)
              .Range(0, 9e18));
    sampling.VisitFields(visit);
    visit(Field("print_only", print_only, "Only the homography").Flag("-").Role(kRun));
    visit(Field("bench", bench, "Time decoding and IPM per frame (single thread, nothing written)")
              .Role(kRun));
    visit(Field("progress", progress, "Progress bar").Flag("--no-progress").Role(kRun));
  }

  // Throws Error naming the bad field.
  void Validate() const;
  // "options:\n" and the YAML of the recorded fields (FieldsToYaml).
  std::string ToYaml() const;
};

struct IpmSummary {
  Eigen::Matrix3d image_from_bev = Eigen::Matrix3d::Zero();
  BevGrid grid;  // the grid used (after overrides)
  int bev_rows = 0, bev_cols = 0;
  int valid_cells = 0;
  int frames_selected = 0;            // of the whole traversal (all shards)
  int frames_in_shard = 0;            // of this run's block (= frames_selected unless sharded)
  int frames_written = 0;             // of this run's block
  std::vector<std::string> failures;  // one line per frame that was skipped
  double seconds = 0;                 // the whole run, including opening and the map
  double map_seconds = 0;             // building the lens table + sampling map
  // Bench only: mean per-frame times, single thread, sequential.
  double decode_ms = 0;          // PNG decode + demosaic
  double ipm_ms = 0;             // mip pyramid + anti-aliased sampling
  double point_ipm_ms = 0;       // plain bilinear sampling through the same map (no prefilter)
  double undistort_warp_ms = 0;  // SDK-style undistort + cv::warpPerspective, for comparison
  double map_pair_ms = 0;        // one BevMapper::MapPair (buffers reused), as stitching calls it
  double FramesPerSecond() const { return seconds > 0 ? frames_written / seconds : 0; }
};

// Runs the command. A frame that cannot be read is reported (LogWarning and
// summary.failures) and skipped.
IpmSummary RunIpm(const IpmOptions& options);

}  // namespace bipm
