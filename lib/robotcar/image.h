// RobotCar images: 8-bit single-channel PNGs holding a Bayer mosaic.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "image/bayer.h"
#include "image/png_io.h"

namespace bipm {

// stereo/* -> GBRG, mono_* -> RGGB (the SDK's choice). Throws Error otherwise.
BayerPattern DefaultBayerPattern(const std::string& camera_dir);

// Largest accepted image side and pixel count; anything larger is refused
// before a byte of pixel data is decoded.
constexpr int kMaxImageSide = 16384;
constexpr int64_t kMaxImagePixels = 64LL * 1024 * 1024;

struct PngHeader {
  int width = 0;
  int height = 0;
  int bit_depth = 0;
  int color_type = 0;  // 0 grey, 2 RGB, 3 palette, 4 grey+alpha, 6 RGBA
};

// Reads and validates the PNG signature and IHDR chunk only. Throws
// InputError naming the file for a missing, short or non-PNG file, or for
// absurd dimensions.
PngHeader ReadPngHeader(const std::filesystem::path& png);

// Loads a Bayer PNG and demosaics it into BGR. Throws InputError naming the
// file for a missing, truncated, non-PNG, non-8-bit or multi-channel file,
// and when expected_width/height (0 = any) do not match.
cv::Mat LoadBayerImage(const std::filesystem::path& png, BayerPattern pattern,
                       DemosaicMethod method, int expected_width = 0, int expected_height = 0);
// The same with kDefaultDemosaicMethod (stages use the calibration's method).
cv::Mat LoadBayerImage(const std::filesystem::path& png, BayerPattern pattern,
                       int expected_width = 0, int expected_height = 0);

// The raw mosaic without demosaicing (same checks).
cv::Mat LoadBayerMosaic(const std::filesystem::path& png, int expected_width = 0,
                        int expected_height = 0);

}  // namespace bipm
