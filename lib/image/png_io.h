// PNG encoding and atomic writing of OpenCV images (core/png.h's encoder),
// for every stage that writes images.
#pragma once

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

namespace bipm {

// PNG bytes of an 8- or 16-bit image of 1 to 4 channels in OpenCV's BGR(A)
// order, through core/png.h's fast encoder; throws Error for other types.
std::vector<uint8_t> EncodePng(const cv::Mat& image);
// EncodePng, written atomically (core/files.h's WriteFileAtomic).
void WritePngAtomic(const std::filesystem::path& path, const cv::Mat& image);

}  // namespace bipm
