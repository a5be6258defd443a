// Reading and writing the RobotCar SDK's models/ files.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "camera/camera_model.h"

namespace bipm {

// The SDK's camera-directory to model-name mapping:
// stereo/centre -> stereo_narrow_left, stereo/left -> stereo_wide_left,
// stereo/right -> stereo_wide_right, mono_* -> same name. Throws on unknown.
std::string SdkModelNameForCamera(const std::string& camera_dir);

struct SdkIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Pose camera_from_image = Pose::Identity();  // G_camera_image
};

// models/<name>.txt; throws InputError naming file and line.
SdkIntrinsics ReadSdkIntrinsics(const std::filesystem::path& path);
void WriteSdkIntrinsics(const std::filesystem::path& path, const SdkIntrinsics& intrinsics);

// models/<name>_distortion_lut.bin: 2*N little-endian float64, x then y.
// Refuses a file whose length does not equal 2*width*height*8 before reading it.
void ReadSdkLut(const std::filesystem::path& path, int width, int height,
                std::vector<double>* lut_x, std::vector<double>* lut_y);
void WriteSdkLut(const std::filesystem::path& path, const std::vector<double>& lut_x,
                 const std::vector<double>& lut_y);

// Intrinsics + LUT of `model_name` from `models_dir`, for an image of the given size.
std::unique_ptr<LutCameraModel> LoadSdkCameraModel(const std::filesystem::path& models_dir,
                                                   const std::string& model_name, int width,
                                                   int height);

}  // namespace bipm
