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

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "bev/sampling_map.h"
#include "bev/stitch.h"
#include "bev/view_refine.h"
#include "core/option_fields.h"
#include "core/shard.h"
#include "dataset/splits.h"

namespace bipm {

namespace fs = std::filesystem;

// The images of one item, in folder order: <split>_<name>/<id>.png.
enum PairsOutput : unsigned {
  kOutputA = 1u << 0,           // front image
  kOutputB = 1u << 1,           // stitched label
  kOutputIpm = 1u << 2,         // homography IPM of frame i (baseline)
  kOutputMask = 1u << 3,        // label coverage
  kOutputProvenance = 1u << 4,  // 16-bit frame offsets
  kOutputGt = 1u << 5,          // synthetic traversals: true BEV
  kOutputGtMark = 1u << 6,      // ... true road-marking mask
  kOutputGtFree = 1u << 7,      // ... share of views seeing the cell unoccluded
};
inline constexpr int kPairsOutputCount = 8;
inline constexpr const char* kPairsOutputNames[kPairsOutputCount] = {
    "A", "B", "ipm", "mask", "provenance", "gt", "gtmark", "gtfree"};
// Parses "B,mask" into a PairsOutput bit set; throws Error on an empty list
// or an unknown name (naming the valid ones).
unsigned ParsePairsOutputs(const std::string& text);

struct PairsOptions {
  // Inputs: traversal directories (in order) and/or a traversal list file
  // (ReadTraversalList) resolved against root; the calibration YAML
  // (lib/bev/calibration.h); an SDK models directory override; the dataset
  // directory (created if absent).
  std::vector<fs::path> traversals;
  fs::path list_file;
  fs::path root;
  fs::path calibration;
  fs::path models_dir;
  // Directory with ins.txt (the INS's pose in the vehicle frame); empty =
  // <traversal>/extrinsics when it holds one, else the INS poses are taken as
  // the vehicle's.
  fs::path extrinsics_dir;
  fs::path out;

  StitchOptions stitch;    // fusion policy, exposure compensation and friends
  BevMapOptions sampling;  // anti-aliased sampling of each frame

  // Poses of the candidate views relative to the label frame: "vo" (the VO
  // chain as it is), "ins" (gps/ins.csv), "refined" (VO, then each view
  // aligned photometrically on the road plane, lib/bev/view_refine.h).
  // Default refined: on realistic VO error it recovers the far band (+4.8
  // dB) and on exact VO the window keeps VO (the VO gate, docs/pairs.md).
  std::string poses = "refined";
  // How a relative pose places view j: "planar" (along the road plane only:
  // x, y and yaw, with the calibration's height, pitch and roll for every
  // frame; geometry/road_plane.h PlanarMotion) or "full" (the source's six
  // degrees of freedom). Planar is the default: at realistic VO error a VO
  // chain's pitch and height drift cost 3.0 dB in the far band on VO alone
  // and 6.6 dB after refinement (docs/pairs.md), while what it gives up, the
  // body's own pitch and heave on the suspension, the calibration's plane of
  // frame i ignores as well.
  std::string pose_model = "planar";
  PoseRefineOptions refine;

  int stride = 1;                             // a label at every stride-th frame
  double min_coverage = 0.3;                  // labels covering less are skipped
  std::string splits = "train=0.8,test=0.2";  // split names and fractions
  double tile_size = 100.0;                   // geographic split tiles (m)
  uint64_t split_seed = 0;                    // seed of the tile-to-split hash

  // The candidate window. By default a label's candidates go on until no
  // later frame can improve any cell: the grid has left frame j's image (or
  // its camera has passed the far edge), the VO chain breaks or the traversal
  // ends. These only limit it (0 = no limit):
  int max_frames = 0;            // candidate frames per label, the origin included
  double max_seconds = 30.0;     // candidates lie at most this long after the origin
  int window_memory_mib = 2048;  // decoded candidate frames of one label at most
  // A candidate is skipped unless it moved this far (m) or turned this much
  // (rad) since the previous accepted one: standing still adds nothing. Small
  // enough that every frame of a slow drive (>= 1.6 m/s at 16 Hz) counts:
  // each is another phase and exposure of the same cells for the fusion
  // (0.5 m cost 0.14-0.27 dB per band after a standstill at 5 m/s).
  double min_motion = 0.1;
  double min_rotation = 0.02;
  // ... or unless this long (s) has passed: at a standstill, views spread in
  // time still let robust fusion outvote objects moving past.
  double min_interval = 0.0;

  // Front image (A): crop X Y W H of the undistorted image (0 width/height =
  // to the image edge), then resized to W x H (0 = half the crop, rounded
  // down to a multiple of 16). Sizes must be multiples of 16 (the generator
  // down-samples four times).
  std::array<int, 4> crop{};
  std::array<int, 2> a_size{};

  bool write_provenance = true;    // <split>_provenance/<id>.png (16-bit frame offsets)
  bool write_ground_truth = true;  // <split>_gt*/ for synthetic traversals
  int gt_supersample = 2;          // supersampling of the ground-truth rendering
  // The images to write, comma-separated names of kPairsOutputNames (default
  // all of them; provenance only with write_provenance, gt/gtmark/gtfree
  // only where ground truth is written). Work for an image not written is
  // skipped (no front image without A, no IPM baseline without ipm, no
  // ground-truth rendering without gt/gtmark/gtfree); the label itself is
  // always built (its coverage decides whether the item is written).
  // Recorded, not hashed: the choice changes no file's bytes. On resume an
  // item whose record lacks a wanted file is regenerated ("outputs
  // missing"); one with more files than wanted is kept.
  std::string outputs = "A,B,ipm,mask,provenance,gt,gtmark,gtfree";

  int cache_frames = 0;  // decoded frames kept at most (0 = automatic)
  bool dry_run = false;  // only report what would be (re)generated
  // --shard K/N: build only block K of the work list (core/shard.h), write
  // only those items and the shard record .shards/K-of-N.txt; the
  // dataset-level files are left to `bipm merge` (lib/pipeline/pairs_shards.h).
  // Not a field: a shard's items and a merged dataset are the bytes of an
  // unsharded run. Default: not sharded.
  ShardSpec shard;
  bool progress = true;  // progress bar on stderr (when it is a terminal)

  // The one list of the fields (core/option_fields.h): CLI, validation, the
  // options block of dataset.yaml and the item hash all come from it.
  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kInput = FieldRole::kRun;  // paths: identified by their contents
    visit(Field("traversals", traversals, "Traversal directories").Flag("TRAVERSAL").Role(kInput));
    visit(Field("list_file", list_file, "Traversal list file (bipm manifest select output)")
              .Flag("--list")
              .Role(kInput));
    visit(Field("root", root, "Directory holding the traversals of --list").Role(kInput));
    visit(Field("calibration", calibration, "Calibration file (YAML, lib/bev format)")
              .Flag("--calib")
              .Role(kInput));
    visit(Field("models_dir", models_dir, "Camera models directory override").Role(kInput));
    visit(Field("extrinsics_dir", extrinsics_dir,
                "Directory with ins.txt (default: <traversal>/extrinsics when present)")
              .Role(kInput));
    visit(Field("out", out, "Dataset directory").Role(kInput));
    stitch.VisitFields(visit);
    sampling.VisitFields(visit);
    visit(Field("poses", poses,
                "Poses of the views: vo | ins | refined (VO, photometrically refined)")
              .Check([](const std::string& p) {
                BIPM_CHECK(p == "vo" || p == "ins" || p == "refined",
                           "must be vo, ins or refined, got '", p, "'");
              }));
    visit(Field("pose_model", pose_model,
                "Relative poses along the road plane (planar: x, y, yaw) or as given (full)")
              .Check([](const std::string& m) {
                BIPM_CHECK(m == "planar" || m == "full", "must be planar or full, got '", m, "'");
              }));
    refine.VisitFields(visit);
    visit(Field("stride", stride, "A label at every N-th frame")
              .Role(FieldRole::kRecord)
              .Range(1, 100000));
    visit(Field("min_coverage", min_coverage, "Skip labels covering less of the grid than this")
              .Range(0, 1));
    visit(Field("splits", splits, "Split fractions, e.g. train=0.8,test=0.2")
              .Role(FieldRole::kRecord)
              .Check([](const std::string& s) { ParseSplits(s); }));
    visit(Field("tile_size", tile_size, "Geographic split tile size, metres")
              .Role(FieldRole::kRecord)
              .Range(1, 1e6));
    visit(
        Field("split_seed", split_seed, "Seed of the tile-to-split hash").Role(FieldRole::kRecord));
    visit(Field("max_frames", max_frames, "Candidate frames per label at most (0 = no cap)")
              .Range(0, 65000));
    visit(Field("max_seconds", max_seconds, "Candidates within this time at most (0 = no cap)")
              .Range(0, 3600));
    visit(Field("window_memory_mib", window_memory_mib,
                "Decoded candidate frames of one label at most this many MiB (0 = no cap)")
              .Range(0, 1 << 22));
    visit(Field("min_motion", min_motion,
                "Skip candidates that moved less than this (m) since the last one")
              .Range(0, 100));
    visit(Field("min_rotation", min_rotation, "... and turned less than this (rad)").Range(0, 3.2));
    visit(Field("min_interval", min_interval,
                "... unless this long (s) has passed: standstill views for robust (0 = never)")
              .Range(0, 3600));
    visit(Field("crop", crop, "Crop of the undistorted front image: X Y W H")
              .Check([](const std::array<int, 4>& c) {
                BIPM_CHECK(c[0] >= 0 && c[1] >= 0 && c[2] >= 0 && c[3] >= 0,
                           "the crop must not be negative");
              }));
    visit(Field("a_size", a_size, "Front image size W H (multiples of 16, 0 = automatic)")
              .Check([](const std::array<int, 2>& a) {
                BIPM_CHECK(a[0] >= 0 && a[1] >= 0 && a[0] % 16 == 0 && a[1] % 16 == 0 &&
                               a[0] <= 8192 && a[1] <= 8192,
                           "must be multiples of 16 up to 8192 (0 = automatic), got ", a[0], "x",
                           a[1]);
              }));
    visit(Field("write_provenance", write_provenance, "Write <split>_provenance/")
              .Flag("--no-provenance"));
    visit(Field("write_ground_truth", write_ground_truth,
                "Write <split>_gt*/ for synthetic traversals")
              .Flag("--no-ground-truth"));
    visit(Field("gt_supersample", gt_supersample, "Supersampling of the ground truth").Range(1, 8));
    visit(Field("outputs", outputs,
                "Images to write, comma-separated names of the default's (B,mask: only the labels)")
              .Role(FieldRole::kRecord)
              .Check([](const std::string& s) { ParsePairsOutputs(s); }));
    visit(Field("cache_frames", cache_frames, "Decoded frames kept at most (0 = automatic)")
              .Role(FieldRole::kRun)
              .Range(0, 100000));
    visit(Field("dry_run", dry_run, "List the items that would be (re)generated; write nothing")
              .Role(FieldRole::kRun));
    visit(Field("progress", progress, "Progress bar").Flag("--no-progress").Role(FieldRole::kRun));
  }

  // Throws Error naming the option.
  void Validate() const;
  // Canonical text of every option that changes an item's bytes (hashed);
  // the refinement's fields only under poses "refined".
  std::string ItemDescribe() const;
  // YAML map of the recorded options (written into dataset.yaml).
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
  // Its wall-clock parts: before the workers start (plan, decisions, cache),
  // while they build the labels, and after (manifests, dataset.yaml). The
  // first and last are serial whatever the thread count.
  double setup_seconds = 0.0, build_seconds = 0.0, finish_seconds = 0.0;
  // Seconds spent in each step of building the labels, summed over the
  // workers ("decode", "pyramid", "ipm baseline", "front image", "label",
  // "ground truth", "png + write"); `bipm bench` sets them against the floor.
  std::map<std::string, double> phase_seconds;
  // --poses refined, over the pairs written: views refined, views that kept
  // their VO pose, the largest shift (m).
  int64_t refine_views = 0;
  int64_t refine_fallbacks = 0;
  int64_t refine_dropped = 0;          // of the fallbacks, left out of the label (on the bound)
  int64_t refine_followed = 0;         // between keyframes, placed by the chain
  int64_t refine_windows_kept_vo = 0;  // labels whose corrections were all insignificant
  double refine_max_shift = 0.0;
  // Where a second pose source exists (PairRecord::source_gap_m), over the
  // pairs written: labels compared, the largest gap (m) and the range of the
  // path-length ratios.
  int64_t source_compared = 0;
  double source_gap_max_m = 0.0;
  double source_scale_min = 0.0, source_scale_max = 0.0;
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
