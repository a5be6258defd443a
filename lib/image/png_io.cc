#include "image/png_io.h"

#include "core/error.h"
#include "core/files.h"
#include "core/png.h"

namespace bipm {

std::vector<uint8_t> EncodePng(const cv::Mat& image) {
  BIPM_CHECK(!image.empty(), "png: empty image");
  BIPM_CHECK(image.depth() == CV_8U || image.depth() == CV_16U,
             "png: only 8- and 16-bit unsigned images, not OpenCV type ", image.type());
  PngImage png;
  png.pixels = image.data;
  png.width = image.cols;
  png.height = image.rows;
  png.channels = image.channels();
  png.bit_depth = image.depth() == CV_16U ? 16 : 8;
  png.row_stride = image.step[0];
  png.bgr_order = true;
  return EncodePng(png);
}

void WritePngAtomic(const std::filesystem::path& path, const cv::Mat& image) {
  const std::vector<uint8_t> bytes = EncodePng(image);
  WriteFileAtomic(path, bytes.data(), bytes.size());
}

}  // namespace bipm
