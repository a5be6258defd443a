// One RobotCar traversal directory: which cameras it has, their frame lists,
// and the pose sources (VO, INS, GPS). Opening reads the text files only; no
// image is decoded.
//
// Layout (as downloaded from the dataset):
//   <root>/stereo.timestamps        <root>/stereo/{centre,left,right}/<ts>.png
//   <root>/mono_left.timestamps     <root>/mono_left/<ts>.png   (also mono_right, mono_rear)
//   <root>/vo/vo.csv  <root>/gps/ins.csv  <root>/gps/gps.csv
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "robotcar/gps.h"
#include "robotcar/ins.h"
#include "robotcar/problems.h"
#include "robotcar/vo.h"

namespace bipm {

struct CameraStream {
  std::string camera_dir;  // "stereo/centre", "mono_left", ...
  std::filesystem::path image_dir;
  std::filesystem::path timestamps_file;  // empty when listed from the directory
  std::vector<int64_t> timestamps;        // strictly increasing
  std::vector<int> chunks;                // per timestamp; 0 when listed from the directory
};

struct OpenTraversalOptions {
  // Directory with ins.txt; empty = INS poses are those of the INS itself
  // (identity extrinsics). When set but ins.txt is unreadable, INS is not
  // loaded (a problem says why).
  std::filesystem::path extrinsics_dir;
  bool read_vo = true;   // read vo/vo.csv when present
  bool read_ins = true;  // read gps/ins.csv when present
  bool read_gps = true;  // read gps/gps.csv when present
};

struct Traversal {
  std::filesystem::path root;
  std::vector<CameraStream> cameras;
  std::optional<VoData> vo;
  std::optional<InsData> ins;
  std::optional<GpsData> gps;
  Pose vehicle_from_ins = Pose::Identity();
  bool ins_extrinsics_applied = false;
  // Everything the readers reported, plus files that could not be read.
  std::vector<Problem> problems;

  // nullptr when the traversal has no such camera.
  const CameraStream* FindCamera(const std::string& camera_dir) const;
  // Throws Error naming the traversal and the cameras it does have.
  const CameraStream& RequireCamera(const std::string& camera_dir) const;
  std::filesystem::path ImagePath(const CameraStream& camera, int64_t timestamp) const;
};

// The camera directories the opener looks for, in report order.
const std::vector<std::string>& KnownCameraDirs();

// Throws Error when `root` is not a directory. A file that cannot be read
// (bad header, no valid rows) becomes a problem and its source stays empty;
// a camera directory without a timestamps file is listed from its <ts>.png
// files (with a problem saying so).
Traversal OpenTraversal(const std::filesystem::path& root,
                        const OpenTraversalOptions& options = OpenTraversalOptions());

}  // namespace bipm
