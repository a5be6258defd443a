// RobotCar images: 8-bit single-channel PNGs holding a Bayer mosaic.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace bipm {

// Named by the colours of the top-left 2x2 block, row by row (the usual
// convention; OpenCV's COLOR_Bayer* codes name a different 2x2 block).
enum class BayerPattern { kGBRG, kRGGB, kBGGR, kGRBG };

// stereo/* -> GBRG, mono_* -> RGGB (the SDK's choice). Throws Error otherwise.
BayerPattern DefaultBayerPattern(const std::string& camera_dir);
// "gbrg", "RGGB", ... (case-insensitive). Throws Error on anything else.
BayerPattern ParseBayerPattern(const std::string& name);
std::string BayerPatternName(BayerPattern pattern);

// How a mosaic becomes a colour image (measured against the synthetic
// ground truth in docs/demosaic.md):
//   kBilinear   OpenCV's bilinear cvtColor (COLOR_Bayer*2BGR), as the SDK
//   kVng        OpenCV's variable number of gradients (COLOR_Bayer*2BGR_VNG)
//   kEdgeAware  OpenCV's edge-aware interpolation (COLOR_Bayer*2BGR_EA)
//   kMalvar     Malvar-He-Cutler (ICASSP 2004) gradient-corrected linear
//               interpolation, 5x5 kernels, our own implementation
enum class DemosaicMethod { kBilinear, kVng, kEdgeAware, kMalvar };
// The method every stage uses unless the calibration names another.
constexpr DemosaicMethod kDefaultDemosaicMethod = DemosaicMethod::kMalvar;
// "bilinear", "vng", "edge-aware" (also "ea"), "malvar" (case-insensitive).
// Throws Error naming the accepted names on anything else.
DemosaicMethod ParseDemosaicMethod(const std::string& name);
// The canonical lower-case name ParseDemosaicMethod reads back.
std::string DemosaicMethodName(DemosaicMethod method);

// Demosaics a CV_8UC1 mosaic (at least 2x2) into CV_8UC3 BGR of the same
// size. Every method puts each colour where `pattern` says it is.
cv::Mat DemosaicBayer(const cv::Mat& mosaic, BayerPattern pattern,
                      DemosaicMethod method = kDefaultDemosaicMethod);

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
// PNG bytes of an 8- or 16-bit image of 1 to 4 channels in OpenCV's BGR(A)
// order, through core/png.h's fast encoder; throws Error for other types.
std::vector<uint8_t> EncodePng(const cv::Mat& image);
// EncodePng, written atomically (core/files.h's WriteFileAtomic).
void WritePngAtomic(const std::filesystem::path& path, const cv::Mat& image);

// The raw mosaic without demosaicing (same checks).
cv::Mat LoadBayerMosaic(const std::filesystem::path& png, int expected_width = 0,
                        int expected_height = 0);

}  // namespace bipm
