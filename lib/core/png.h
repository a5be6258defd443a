// A PNG encoder for the outputs the toolchain writes by the thousand (labels,
// masks, provenance maps, BEV images, synthetic frames). OpenCV's encoder
// spends most of its time in libpng's adaptive filter search (about 10 ms on
// a 640x480 colour image even when deflate stores the data uncompressed);
// here each row takes the cheapest of the None, Sub and Up filters by the
// usual sum-of-absolute-differences rule and deflate runs at level 1 with the
// run-length strategy. The files are ordinary PNGs that any decoder reads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace bipm {

struct PngImage {
  const uint8_t* pixels = nullptr;  // first row
  int width = 0;
  int height = 0;
  int channels = 0;        // 1 grey, 2 grey+alpha, 3 colour, 4 colour+alpha
  int bit_depth = 8;       // 8, or 16 (samples in host order)
  size_t row_stride = 0;   // bytes from one row to the next (0: packed)
  bool bgr_order = false;  // colour samples as B, G, R (OpenCV's order)
};

// Encodes `image`; throws Error on a shape PNG cannot hold.
std::vector<uint8_t> EncodePng(const PngImage& image);

}  // namespace bipm
