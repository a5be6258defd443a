// `bipm pairs`: stitched BEV training labels from future frames, written as a
// pix2pixHD-style dataset of (front image, label) pairs.
//
// For label frame i the candidate frames j = i, i+1, ... (poses from the VO
// trajectory, interpolated at the image timestamps) are resampled onto frame
// i's BEV grid through the road plane, fused per cell (lib/bev/stitch.h) and
// written with the single-frame homography IPM of frame i as the baseline.
// See docs/pairs.md for the layout, the manifest and the resume rules.
//
// Item ids are "<traversal>_<timestamp>"; the work list is ordered by
// traversal (in the given order) then timestamp, and every item is computed
// from its own inputs only, so any subset (a shard) gives the same bytes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "bev/sampling_map.h"
#include "bev/stitch.h"
#include "core/shard.h"

namespace bipm {

namespace fs = std::filesystem;

struct PairsOptions {
  // Traversal directories, in order. Required unless list_file is set.
  std::vector<fs::path> traversals;
  // Alternative (added after `traversals`): a traversal list file
  // (ReadTraversalList) resolved against root. Default: none.
  fs::path list_file;
  fs::path root;
  // Calibration YAML (lib/bev/calibration.h). Required.
  fs::path calibration;
  // Overrides the calibration's SDK models directory. Default: none.
  fs::path models_dir;
  // Dataset directory; created if absent. Required.
  fs::path out;

  // Fusion policy, exposure compensation and friends. Default: latest, on.
  StitchOptions stitch;
  // Anti-aliased sampling of each frame. Default: BevMapOptions().
  BevMapOptions sampling;

  // A label at every stride-th frame of the camera stream. Default 1.
  int stride = 1;
  // Labels whose covered fraction of the grid is lower are skipped. Default 0.3.
  double min_coverage = 0.3;
  // Split names and fractions. Default "train=0.8,test=0.2".
  std::string splits = "train=0.8,test=0.2";
  // Side of the square geographic tiles that decide the split. Default 100 m.
  double tile_size = 100.0;
  // Seed of the tile-to-split hash. Default 0.
  uint64_t split_seed = 0;

  // Candidate frames per label (the origin included). Default 40.
  int max_frames = 40;
  // Candidates lie at most this long after the origin. Default 8 s.
  double max_seconds = 8.0;
  // A candidate is skipped unless it moved this far (metres) or turned this
  // much (radians) since the previous accepted one: standing still adds
  // nothing. Default 0.5 m, 0.02 rad.
  double min_motion = 0.5;
  double min_rotation = 0.02;

  // Front image (A): crop of the undistorted image (0 width/height = the whole
  // image), then resized to a_width x a_height (0 = half the crop, rounded
  // down to a multiple of 16). Both must be multiples of 16 (the generator
  // down-samples four times).
  int crop_x = 0, crop_y = 0, crop_width = 0, crop_height = 0;
  int a_width = 0, a_height = 0;

  // Write <split>_provenance/<id>.png (16-bit frame offsets). Default true.
  bool write_provenance = true;
  // Write <split>_gt and <split>_gtmark for synthetic traversals. Default true.
  bool write_ground_truth = true;
  // Supersampling of the ground-truth rendering. Default 2.
  int gt_supersample = 2;

  // Decoded frames kept at most (0 = automatic: 2 * max_frames + 4 * threads).
  int cache_frames = 0;
  // Only report what would be (re)generated; write nothing. Default false.
  bool dry_run = false;
  // --shard K/N: build only block K of the work list (core/shard.h), write
  // only those items and the shard record .shards/K-of-N.txt; the
  // dataset-level files are left to `bipm merge` (lib/dataset/pairs_shards.h).
  // Not part of ItemDescribe or ToYaml: a shard's items and a merged dataset
  // are the bytes of an unsharded run. Default: not sharded.
  ShardSpec shard;
  // Progress bar on stderr (when it is a terminal). Default true.
  bool progress = true;

  // Throws Error naming the option.
  void Validate() const;
  // Canonical text of every option that changes an item's bytes (hashed).
  std::string ItemDescribe() const;
  // YAML map of all options (written into dataset.yaml).
  std::string ToYaml() const;
};

struct PairsSummary {
  int64_t items = 0;        // labels in the work list (of this shard, when sharded)
  int64_t total_items = 0;  // labels in the whole work list (all shards)
  ShardSpec shard;          // the shard run (disabled: the whole list)
  int64_t shard_begin = 0;  // this shard's block [shard_begin, shard_begin + items)
  int64_t written = 0;      // pairs (re)generated in this run
  int64_t kept = 0;         // items already complete with the same hash
  int64_t regenerated = 0;  // of `written`: items whose hash or files changed
  int64_t skipped = 0;      // labels not written (all reasons)
  std::map<std::string, int64_t> skipped_by_reason;
  std::map<std::string, int64_t> pairs_by_split;  // written + kept pairs per split
  int64_t removed_stale = 0;                      // stored items no longer in the work list
  int64_t frames_decoded = 0;                     // decodes by the frame cache
  int64_t frames_failed = 0;                      // frames that could not be read
  int64_t cache_peak = 0;                         // most frames resident at once
  double seconds = 0.0;
  // Seconds spent in each step of building the labels, summed over the
  // workers ("decode", "pyramid", "ipm baseline", "front image", "label",
  // "ground truth", "png + write"); `bipm bench` sets them against the floor.
  std::map<std::string, double> phase_seconds;
  // Dry run: one line per item to (re)generate: "generate <id>" or
  // "regenerate <id> (<why>)".
  std::vector<std::string> plan;
  std::string ToString() const;  // the end-of-run summary
};

// Validates, plans, builds every missing or outdated item in parallel (TBB),
// then writes manifest.csv, manifest.jsonl, labels.geojson and dataset.yaml
// (FinalizePairsDataset). With options.shard: only the shard's items, then
// its shard record; `bipm merge` (MergeShards) writes the rest.
PairsSummary RunPairs(const PairsOptions& options);

// The largest multiple of 16 not above value / 2 (at least 16).
int DefaultFrontSize(int crop_size);

}  // namespace bipm
