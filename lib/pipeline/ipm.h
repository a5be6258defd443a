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
#include "core/shard.h"

namespace bipm {

struct IpmOptions {
  fs::path traversal;                  // required: the RobotCar traversal directory
  fs::path calibration;                // required: --calib FILE
  std::vector<std::string> overrides;  // --set key=value on the calibration, in order
  fs::path models_dir;                 // "" = calibration's models_dir, else <traversal>/models
  fs::path out;                        // required unless print_only or bench
  std::string camera;                  // "" = the calibration's camera.dir
  int every = 1;                       // every N-th frame (>= 1)
  int64_t start = 0;                   // first timestamp (inclusive); 0 = the first frame
  int64_t end = 0;                     // last timestamp (inclusive); 0 = the last frame
  BevMapOptions sampling;              // anti-aliasing (default on) and validity settings
  bool print_only = false;             // only compute the homography (no frames read)
  bool bench = false;                  // time decode and IPM per frame; writes nothing
  bool progress = true;                // progress bar on stderr (when it is a terminal)
  // --shard K/N: only block K of the selected frames (core/shard.h); then
  // `bipm merge`. Not in ToYaml: merged shards give an unsharded run's bytes.
  // Default: not sharded.
  ShardSpec shard;
  // Throws Error naming the bad field.
  void Validate() const;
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
  double decode_ms = 0;     // PNG decode + demosaic
  double ipm_ms = 0;        // mip pyramid + anti-aliased sampling
  double point_ipm_ms = 0;  // plain bilinear sampling through the same map (no prefilter)
  double undistort_warp_ms = 0;
  double map_pair_ms = 0;  // one BevMapper::MapPair (buffers reused), as stitching calls it  //
                           // SDK-style undistort + cv::warpPerspective, for comparison
  double FramesPerSecond() const { return seconds > 0 ? frames_written / seconds : 0; }
};

// Runs the command. A frame that cannot be read is reported (LogWarning and
// summary.failures) and skipped.
IpmSummary RunIpm(const IpmOptions& options);

}  // namespace bipm
