// The calibration file: everything that places BEV cells in a camera image.
//
// One YAML file (see calib/robotcar/stereo_centre.yaml for a commented
// example), keys:
//
//   camera:
//     dir: stereo/centre          # camera directory in the traversal
//     width: 1280                 # raw image size, pixels
//     height: 960
//     bayer: GBRG                 # GBRG|RGGB|BGGR|GRBG; "" = the camera's RobotCar default
//     demosaic: malvar            # bilinear|vng|edge-aware|malvar (robotcar/image.h); absent =
//                                 # kDefaultDemosaicMethod, chosen in docs/demosaic.md
//     model:
//       kind: sdk                 # sdk: RobotCar models/<name>.txt + LUT; opencv: OpenCV YAML
//       sdk_name: stereo_narrow_left  # "" = the SDK's name for camera.dir
//       models_dir: ""            # "" = --models-dir, else <traversal>/models
//       opencv_yaml: ""           # kind opencv: camera_matrix, distortion_coefficients, ...
//       intrinsics: [fx, fy, cx, cy]  # optional: the loaded model must have these (±1e-3)
//     vehicle_from_camera: [x, y, z, roll, pitch, yaw]  # extrinsics, SDK order;
//                                 # zeros for stereo/centre (vehicle frame = stereo frame)
//   road_plane:                   # relative to the VEHICLE frame, lib/geometry/road_plane.h
//     height: 1.5                 # metres from the vehicle origin down to the road
//     pitch: 0.0                  # radians, nose-up positive (camera looking down: < 0)
//     roll: 0.0                   # radians
//   bev:                          # BEV grid in the road frame, lib/geometry/road_plane.h
//     x_min: 4.0                  # near edge, metres ahead
//     x_max: 29.6                 # far edge (row 0)
//     y_min: -6.4                 # left edge (column 0)
//     y_max: 6.4
//     resolution: 0.05            # metres per BEV pixel
//     multiple_of: 16             # rows and cols must be multiples of this
//   ego_mask:                     # raw-image pixels that show the ego vehicle
//     bonnet_row: -1              # raw rows >= this are the bonnet; -1 = none
//     polygon: []                 # [[u, v], ...] raw pixels, filled; [] = none
//     png: ""                     # raw-size 8-bit PNG, nonzero = ego; "" = none
//
// Relative paths (models_dir, opencv_yaml, png) resolve against the directory
// of the calibration file. Unknown keys are errors (they are usually typos).
#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "camera/camera_model.h"
#include "geometry/pose.h"
#include "geometry/road_plane.h"
#include "robotcar/image.h"

namespace bipm {

namespace fs = std::filesystem;

struct CameraModelRef {
  std::string kind = "sdk";  // "sdk" or "opencv"
  std::string sdk_name;      // "" = SdkModelNameForCamera(camera dir)
  std::string models_dir;    // "" = command's --models-dir, else <traversal>/models
  std::string opencv_yaml;   // for kind "opencv"
  std::optional<std::array<double, 4>> intrinsics;  // expected fx fy cx cy, checked on load
};

struct EgoMaskSpec {
  int bonnet_row = -1;                         // -1 = none
  std::vector<std::array<double, 2>> polygon;  // raw (u, v) vertices
  std::string png;                             // "" = none
};

struct Calibration {
  std::string camera_dir = "stereo/centre";
  int image_width = 1280;
  int image_height = 960;
  std::string bayer;  // "" = DefaultBayerPattern(camera_dir)
  // How every stage (ipm, calibrate, pairs, bench) demosaics the frames.
  DemosaicMethod demosaic = kDefaultDemosaicMethod;
  CameraModelRef model;
  std::array<double, 6> vehicle_from_camera = {0, 0, 0, 0, 0, 0};
  RoadPlane road_plane;
  BevGrid grid;
  int grid_multiple_of = 16;
  EgoMaskSpec ego_mask;

  // Not keys: where the file came from (relative paths resolve here) and the
  // comment block at its top (kept by SaveCalibration when asked to).
  fs::path base_dir;
  std::string leading_comment;

  // Throws Error naming the key on a bad value.
  void Validate() const;
  Pose VehicleFromCamera() const { return PoseFromXyzRpy(vehicle_from_camera); }
  // A path from the file: absolute as is, relative against base_dir.
  fs::path Resolve(const std::string& path) const;
};

// Reads and validates; throws InputError naming file and line.
Calibration LoadCalibration(const fs::path& path);
// The YAML text of `calib`, every key written, with short comments.
std::string CalibrationToYaml(const Calibration& calib);
// Parses YAML text (file_name is for messages; base_dir for relative paths).
Calibration CalibrationFromYaml(const std::string& text, const std::string& file_name,
                                const fs::path& base_dir);
// Writes atomically: comment_block (each line gets "# " unless it already
// starts with '#'), a blank line, then the keys. Pass calib.leading_comment to
// keep the comment of the file it was loaded from.
void SaveCalibration(const fs::path& path, const Calibration& calib,
                     const std::string& comment_block);

// One "key=value" override, dotted key as in the file: "road_plane.pitch=-0.05",
// "bev.resolution=0.1", "camera.model.models_dir=/data/models",
// "camera.vehicle_from_camera=[0,0,0,0,0,0]". Values are YAML. Re-validates;
// throws Error on an unknown key or a bad value (calib is unchanged then).
void ApplyOverride(Calibration* calib, const std::string& key_value);

// The models directory to use: the command's override if not empty, else the
// file's models_dir (resolved), else <traversal_root>/models.
fs::path ResolveModelsDir(const Calibration& calib, const fs::path& traversal_root,
                          const fs::path& models_dir_override);

// The camera model the file names, checked against its image size and
// (when given) its expected intrinsics.
std::shared_ptr<CameraModel> LoadCameraModel(const Calibration& calib,
                                             const fs::path& traversal_root,
                                             const fs::path& models_dir_override);

// Raw-image-sized CV_8UC1 mask, 255 = ego vehicle (bonnet rows, polygon, PNG
// combined); an all-zero image when none is set.
cv::Mat BuildEgoMask(const Calibration& calib);

}  // namespace bipm
