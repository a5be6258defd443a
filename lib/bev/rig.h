// The camera rig every stage opens from a calibration: the camera model, the
// Bayer pattern of its raw images and the ego-vehicle mask, plus the BEV
// mapper built from them. One place, so ipm, calibrate, pairs and bench read
// a calibration the same way.
#pragma once
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>

#include "bev/calibration.h"
#include "bev/sampling_map.h"
#include "camera/camera_model.h"
#include "robotcar/image.h"

namespace bipm {

struct Rig {
  std::shared_ptr<CameraModel> camera;
  BayerPattern bayer = BayerPattern::kGBRG;
  cv::Mat ego_mask;  // raw-image-sized CV_8UC1, 255 = ego vehicle (all zero when none)
  Pose vehicle_from_camera;

  // A mapper of `grid` on the calibration's road plane.
  std::unique_ptr<BevMapper> Mapper(const Calibration& calib, const BevGrid& grid,
                                    const BevMapOptions& options) const;
};

// The calibration's Bayer pattern: its `bayer` key, else the camera's default.
BayerPattern RigBayer(const Calibration& calib);

// Opens the rig of `calib` for a traversal: the models directory is the
// override if given, else the file's, else <traversal_root>/models
// (ResolveModelsDir). Throws Error naming what is missing or inconsistent.
Rig OpenRig(const Calibration& calib, const std::filesystem::path& traversal_root,
            const std::filesystem::path& models_dir_override);

}  // namespace bipm
