// One record per label of a `bipm pairs` dataset, and the manifest files made
// from them (CSV, JSON lines, GeoJSON).
//
// Each item's record is also stored alone as DATASET/.items/<id>.json; it is
// written last, after every image of the item, so it marks the item complete
// (resume) and carries the hash of everything that produced it (regenerate
// exactly the items whose inputs changed).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace bipm {

struct PairRecord {
  std::string id;             // "<traversal>_<timestamp>", unique in the dataset
  std::string traversal;      // directory name of the traversal
  int64_t timestamp = 0;      // label (origin) frame, microseconds
  int64_t frame_index = 0;    // index of the origin frame in the camera stream
  std::string split;          // e.g. "train"; the tile decides
  std::string status;         // "ok" or "skipped"
  std::string reason;         // why skipped (empty when ok)
  int frames_considered = 0;  // candidate frames (origin included)
  int frames_used = 0;        // frames that supplied label cells
  int frames_missing = 0;     // candidates that could not be read
  double coverage = 0.0;      // covered cells / grid cells
  double mean_density = 0.0;  // raw pixels per BEV pixel over covered cells
  // Pose source (vo | ins | refined) and, when refined, the photometric
  // corrections of the views (lib/bev/view_refine.h): views refined, views
  // that kept their VO pose, mean / max shift (m), max yaw (deg), mean final
  // cost per cell of the refined views.
  std::string poses;
  int refine_views = 0;
  int refine_fallbacks = 0;
  int refine_dropped = 0;   // of the fallbacks, views left out of the label (on the bound)
  int refine_followed = 0;  // views between keyframes, placed by the chain (not aligned)
  double refine_mean_shift = 0.0, refine_max_shift = 0.0, refine_max_yaw_deg = 0.0;
  double refine_final_cost = 0.0;
  // The largest squared Mahalanobis distance of a view's smoothed correction
  // from zero, and whether the window kept VO for that (--refine-vo-gate).
  double refine_significance = 0.0;
  bool refine_kept_vo = false;
  // Where gps/ins.csv and VO both cover the window: how the other pose
  // source disagrees with the one used, over the candidates (origin's frame):
  // the largest distance between a candidate's two positions (m), and the
  // other source's path length over the used one's at the last candidate.
  // -1 / 0 where there is no second source.
  double source_gap_m = -1.0;
  double source_scale = 0.0;
  bool has_position = false;  // latitude/longitude from INS
  double latitude = 0.0, longitude = 0.0;
  std::string tile;                // TileKey::ToString()
  std::string hash;                // options + calibration + inputs of this item
  std::vector<std::string> files;  // dataset-relative paths of the item's files
};

// One JSON object on one line (no trailing newline). Numbers have fixed
// precision, so formatting a parsed record gives the same bytes again.
std::string FormatRecordJson(const PairRecord& record);
// Throws InputError naming `source` when the text is not a valid record.
PairRecord ParseRecordJson(const std::string& text, const std::string& source);

// Header + one row per record ("ok" and "skipped" alike), in the given order.
std::string FormatManifestCsv(const std::vector<PairRecord>& records);
std::string FormatManifestJsonl(const std::vector<PairRecord>& records);
// FeatureCollection of the written pairs that have a position (Point, [lon, lat]).
std::string FormatGeoJson(const std::vector<PairRecord>& records);

// Escapes a string for a JSON string literal (without the quotes).
std::string JsonEscape(const std::string& text);

}  // namespace bipm
