// `bipm manifest check`: is a download complete enough for `bipm pairs`?
//
// For every traversal of a list (lib/dataset/manifest_select.h) under a root
// directory: present or not, which sensors are there, the camera's frames
// against its timestamps file (missing, unlisted, unreadable images), VO and
// INS presence and coverage, and an estimate of the labels `bipm pairs` would
// write. Each traversal gets a verdict:
//   OK          everything `bipm pairs` needs is there;
//   INCOMPLETE  present, but something needed is missing (reasons listed);
//   MISSING     no such directory under the root.
// Needed: the camera with a timestamps file and all its listed images (and,
// with check_images, all decodable), a readable vo/vo.csv covering at least
// min_vo_coverage of the frames, and INS when require_ins is set. Everything
// else (INS/GPS absence, VO chain breaks, timestamp gaps) is a note.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/option_fields.h"
#include "robotcar/problems.h"
#include "robotcar/vo.h"

namespace bipm {

namespace fs = std::filesystem;

// Throws Error unless `dir` is empty (not given) or a directory.
void CheckDirectory(const fs::path& dir);
// Throws Error unless `camera` is a RobotCar camera directory (stereo/centre, ...).
void CheckCameraDir(const std::string& camera);

struct ManifestCheckOptions {
  // Directory holding the traversal folders. Required.
  fs::path root;
  // Traversal list (selection CSV or one name per line). Required.
  fs::path list_file;
  // Camera whose frames become labels. Default "stereo/centre".
  std::string camera = "stereo/centre";
  // Label estimate: every stride-th frame, as `bipm pairs --stride`. Default 1.
  int stride = 1;
  // Label estimate: a frame counts as a moving label when VO puts it at least
  // this many metres from the previous counted one (0 = every frame).
  // Default 0.5 (the distance `bipm pairs` needs between useful frames).
  double min_motion = 0.5;
  // A traversal whose continuous VO covers less of the camera's frames is
  // INCOMPLETE. Default 0.9.
  double min_vo_coverage = 0.9;
  // Missing/unreadable gps/ins.csv makes a traversal INCOMPLETE. Default false
  // (pairs uses INS only for latitude/longitude).
  bool require_ins = false;
  // Decode every image of the camera (slow); default false = existence only.
  bool check_images = false;
  // Optional: SDK models / extrinsics to check as well (empty = not checked).
  fs::path models_dir;
  fs::path extrinsics_dir;
  // Optional CSV report (one row per traversal); empty (default) = none.
  fs::path out;
  // Problems FormatManifestCheck lists per traversal (-1 = all). Default 5.
  int max_problems = 5;

  // The one list of the fields (core/option_fields.h): the CLI, Validate and
  // the command line in the CSV report's header (every field but the last two).
  template <typename V>
  void VisitFields(V&& visit) {
    // Recorded, not outputs: what they hold is checked.
    constexpr FieldRole kPath = FieldRole::kRecord;
    visit(Field("root", root, "Directory holding the traversal folders")
              .Flag("root")
              .Required()
              .Role(kPath)
              .Check(CheckDirectory));
    visit(Field("list_file", list_file,
                "Traversal list (a data_manifest/*.csv selection or one name per line)")
              .Flag("--list")
              .Required()
              .Role(kPath));
    visit(Field("camera", camera, "Camera whose frames become labels").Check(CheckCameraDir));
    visit(Field("stride", stride, "Label estimate: every N-th frame (as pairs)").Range(1, 1e6));
    visit(Field("min_motion", min_motion,
                "Label estimate: metres of VO motion since the previous counted frame")
              .Range(0, 1000));
    visit(Field("min_vo_coverage", min_vo_coverage,
                "INCOMPLETE below this fraction of frames with continuous VO")
              .Range(0, 1));
    visit(Field("require_ins", require_ins,
                "A missing or unreadable gps/ins.csv makes a traversal INCOMPLETE"));
    visit(Field("check_images", check_images,
                "Decode every image of the camera (slow; default: existence only)"));
    visit(Field("models_dir", models_dir, "Also check the SDK camera model")
              .Role(kPath)
              .Check(CheckDirectory));
    visit(Field("extrinsics_dir", extrinsics_dir, "Also check extrinsics")
              .Role(kPath)
              .Check(CheckDirectory));
    visit(
        Field("out", out, "Also write a CSV report, one row per traversal").Role(FieldRole::kRun));
    // Only how much of the report stdout shows.
    visit(Field("max_problems", max_problems, "Problems listed per traversal (-1 = all)")
              .Role(FieldRole::kRun)
              .Range(-1, 1e9));
  }

  // Throws Error naming the bad field.
  void Validate() const;
  // The canonical command line of this check (the CSV report's header).
  std::string CommandLine() const;
};

enum class TraversalVerdict { kOk, kIncomplete, kMissing };
const char* VerdictName(TraversalVerdict verdict);  // "OK", "INCOMPLETE", "MISSING"

struct TraversalCheck {
  std::string name;
  fs::path dir;
  TraversalVerdict verdict = TraversalVerdict::kMissing;
  std::vector<std::string> reasons;  // why not OK (needed things missing)
  std::vector<std::string> notes;    // observations that do not block pairs
  std::vector<std::string> sensors;  // "stereo/centre (3000 frames)", "vo", "ins", "gps"
  size_t frames = 0;                 // frames of the camera in its timestamps file
  size_t images_missing = 0;         // listed, no file
  size_t images_unlisted = 0;        // <ts>.png files not in the timestamps file
  size_t images_bad = 0;             // undecodable (check_images only)
  bool has_vo = false, has_ins = false;
  size_t vo_rows = 0, vo_chain_breaks = 0;  // VO poses (rows + 1), breaks
  double vo_coverage = 0;         // fraction of frames with continuous VO (not in a break)
  double ins_coverage = 0;        // fraction of frames within the INS time span
  size_t label_frames = 0;        // stride-th frames with continuous VO: the pairs work list
  size_t moving_labels = 0;       // of those, >= min_motion apart: the label estimate
  std::vector<Problem> problems;  // every fault the readers reported
  // "<name>: OK: ..." / "<name>: INCOMPLETE: reason; reason" / "<name>: MISSING: ..."
  std::string VerdictLine() const;
};

struct ManifestCheckReport {
  ManifestCheckOptions options;
  std::string list_hash;                   // content hash of the list file
  std::vector<TraversalCheck> traversals;  // in list order
  size_t CountVerdict(TraversalVerdict verdict) const;
  bool AllOk() const { return CountVerdict(TraversalVerdict::kOk) == traversals.size(); }
  size_t EstimatedLabels() const;  // sum of moving_labels over OK traversals
};

// Label estimate over one camera stream (timestamps increasing): counts the
// stride-th frames lying in continuous VO (*label_frames) and those at least
// min_motion metres (VO translation) from the previous counted frame, the
// count restarting after a VO chain break (*moving_labels).
void EstimateLabels(const std::vector<int64_t>& frame_times, const VoData& vo, int stride,
                    double min_motion, size_t* label_frames, size_t* moving_labels);

// Checks one traversal directory (need not exist). Options must be valid.
TraversalCheck CheckTraversal(const fs::path& dir, const std::string& name,
                              const ManifestCheckOptions& options);

// Validates, reads the list, checks every traversal, writes options.out when
// set. A camera given with trailing slashes ("stereo/centre/") names the same
// camera; the report's options have it without. Never throws for a
// traversal's faults (they are in the report).
ManifestCheckReport RunManifestCheck(const ManifestCheckOptions& options);

// What the CLI prints: per traversal a verdict line, then indented sensors,
// counts and up to options.max_problems problems (all with a negative value);
// then a summary line.
std::string FormatManifestCheck(const ManifestCheckReport& report);

// traversal,verdict,frames,images_missing,images_unlisted,images_bad,vo,
// vo_coverage,ins,ins_coverage,label_frames,estimated_labels,reasons
std::string FormatManifestCheckCsv(const ManifestCheckReport& report);

}  // namespace bipm
