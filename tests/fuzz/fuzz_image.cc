// Image decoding: PNG header check and Bayer load + demosaic.
#include "core/error.h"
#include "fuzz/fuzz_util.h"
#include "robotcar/image.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = bipm::fuzz::WriteInput(data, size, "frame.png");
  try {
    const bipm::PngHeader header = bipm::ReadPngHeader(path);
    if (header.width <= 0 || header.height <= 0 || header.width > bipm::kMaxImageSide ||
        header.height > bipm::kMaxImageSide) {
      __builtin_trap();
    }
    const cv::Mat bgr = bipm::LoadBayerImage(path, bipm::BayerPattern::kGBRG);
    if (bgr.type() != CV_8UC3 || bgr.cols != header.width || bgr.rows != header.height) {
      __builtin_trap();
    }
  } catch (const bipm::Error&) {
  }
  return 0;
}
