// `bipm info`: what a user needs to know about a traversal before a long run.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/option_fields.h"
#include "robotcar/problems.h"

namespace bipm {

struct InspectOptions {
  std::filesystem::path traversal_dir;  // required; must be a directory
  std::filesystem::path models_dir;     // default empty: camera models not checked
  std::filesystem::path
      extrinsics_dir;         // default empty: extrinsics not checked, INS poses are the INS's
  std::string camera;         // default empty: every camera; else e.g. "stereo/centre"
  bool check_images = false;  // default false: only existence; true: decode every image
  double gap_factor = 1.5;    // default 1.5: a gap is > gap_factor * median frame period

  // The one list of the fields (core/option_fields.h): the CLI and Validate.
  // Every one shapes the report (stdout only: no YAML, no digest).
  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kPath = FieldRole::kRecord;  // what they hold is inspected
    visit(Field("traversal_dir", traversal_dir,
                "Traversal directory (holds stereo.timestamps, stereo/centre, vo/vo.csv, "
                "gps/ins.csv, ...)")
              .Flag("TRAVERSAL_DIR")
              .Required()
              .Role(kPath));
    visit(Field("models_dir", models_dir,
                "SDK models/ directory (<model>.txt and <model>_distortion_lut.bin)")
              .Role(kPath)
              .Check(CheckInspectDirectory));
    visit(Field("extrinsics_dir", extrinsics_dir, "SDK extrinsics/ directory")
              .Role(kPath)
              .Check(CheckInspectDirectory));
    visit(
        Field("camera", camera, "Only this camera (stereo/centre|left|right, mono_left|right|rear)")
            .Check(CheckInspectCamera));
    visit(Field("check_images", check_images,
                "Decode every listed image (slow) instead of only checking that it exists"));
    visit(Field("gap_factor", gap_factor, "Report gaps longer than this many median frame periods")
              .OpenRange(1, 1e6));
  }
  // Throws Error naming the bad field.
  void Validate() const;
  // Throws Error unless `dir` is empty (not checked) or exists.
  static void CheckInspectDirectory(const std::filesystem::path& dir);
  // Throws Error unless `camera` is empty (every camera) or a known camera directory.
  static void CheckInspectCamera(const std::string& camera);
};

struct TimestampGap {
  int64_t after = 0;   // last frame before the gap
  int64_t before = 0;  // first frame after it
};

struct CameraReport {
  std::string camera_dir;
  std::filesystem::path image_dir;
  std::string timestamps_source;  // the timestamps file, or "directory listing"
  size_t frames = 0;
  int64_t first_timestamp = 0, last_timestamp = 0;
  int64_t median_period_us = 0;  // 0 with fewer than two frames
  double frame_rate_hz = 0;      // 1e6 / median period
  std::vector<TimestampGap> gaps;
  size_t images_missing = 0;              // listed but no file
  size_t images_checked = 0;              // decoded (check_images)
  size_t images_bad = 0;                  // failed to decode or wrong size (check_images)
  int image_width = 0, image_height = 0;  // from the first image's PNG header; 0 = unknown
  std::string bayer_pattern;
  std::string model_name;    // SDK model the camera uses
  std::string model_status;  // one line: found / missing / not checked
  bool model_ok = false;     // intrinsics and LUT readable and the LUT fits the images
  std::string extrinsics_status;
  double vo_coverage = 0, ins_coverage = 0, gps_coverage = 0;  // fraction of frames covered
  // Frames strictly between a VO break row's previous source and its source:
  // their interpolated VO pose spans unknown motion.
  size_t frames_in_vo_breaks = 0;
};

struct PoseSourceReport {
  std::string name;  // "VO", "INS", "GPS"
  std::filesystem::path file;
  bool present = false;  // the file exists
  bool loaded = false;   // it was read (possibly with problems)
  size_t rows = 0;
  int64_t first_timestamp = 0, last_timestamp = 0;
  double rate_hz = 0;        // rows per second over the span
  size_t chain_breaks = 0;   // VO only
  size_t rows_not_good = 0;  // INS only: ins_status != INS_SOLUTION_GOOD
  std::string note;          // e.g. whether INS extrinsics were applied
};

struct TraversalReport {
  std::filesystem::path root;
  InspectOptions options;
  std::vector<CameraReport> cameras;
  PoseSourceReport vo, ins, gps;
  int64_t first_timestamp = 0, last_timestamp = 0;  // over all cameras
  std::vector<Problem> problems;                    // warnings: per-row/per-frame/per-file faults
  std::vector<std::string> fatal;                   // structural failures (no cameras, ...)
  bool ok() const { return fatal.empty(); }
};

// Throws Error when the options are invalid or the traversal directory does
// not exist; every other fault ends up in the report.
TraversalReport InspectTraversal(const InspectOptions& options);

// Human-readable summary (what `bipm info` prints). Lists every problem.
std::string FormatTraversalReport(const TraversalReport& report);

// "2014-12-12 10:45:15.123456 UTC" for a UNIX-microsecond timestamp.
std::string FormatUtcTimestamp(int64_t timestamp_us);

}  // namespace bipm
