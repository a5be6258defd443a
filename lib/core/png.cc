#include "core/png.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <cstring>

#include "core/error.h"

namespace bipm {
namespace {

void PutUint32(std::vector<uint8_t>* out, uint32_t value) {
  for (int shift = 24; shift >= 0; shift -= 8) {
    out->push_back(static_cast<uint8_t>(value >> shift));
  }
}

void PutChunk(std::vector<uint8_t>* out, const char type[4], const uint8_t* data, size_t size) {
  BIPM_CHECK(size <= 0x7fffffffu, "png: chunk of ", size, " bytes is too large");
  PutUint32(out, static_cast<uint32_t>(size));
  const size_t type_at = out->size();
  out->insert(out->end(), type, type + 4);
  out->insert(out->end(), data, data + size);
  const uLong crc = crc32(0L, out->data() + type_at, static_cast<uInt>(size + 4));
  PutUint32(out, static_cast<uint32_t>(crc));
}

// The filter's cost: bytes read as signed, summed by magnitude (libpng's and
// the PNG specification's recommended heuristic).
uint64_t Cost(const uint8_t* row, size_t size) {
  uint64_t cost = 0;
  for (size_t i = 0; i < size; ++i) {
    cost += static_cast<uint64_t>(std::abs(static_cast<int8_t>(row[i])));
  }
  return cost;
}

}  // namespace

std::vector<uint8_t> EncodePng(const PngImage& image) {
  BIPM_CHECK(image.pixels != nullptr, "png: no pixels");
  BIPM_CHECK(image.width > 0 && image.height > 0, "png: bad size ", image.width, "x", image.height);
  BIPM_CHECK(image.channels >= 1 && image.channels <= 4, "png: ", image.channels, " channels");
  BIPM_CHECK(image.bit_depth == 8 || image.bit_depth == 16, "png: bit depth ", image.bit_depth);
  const size_t sample_bytes = static_cast<size_t>(image.bit_depth / 8);
  const size_t pixel_bytes = sample_bytes * static_cast<size_t>(image.channels);
  const size_t row_bytes = pixel_bytes * static_cast<size_t>(image.width);
  const size_t stride = image.row_stride ? image.row_stride : row_bytes;
  BIPM_CHECK(stride >= row_bytes, "png: row stride ", stride, " < row size ", row_bytes);
  BIPM_CHECK(static_cast<double>(row_bytes + 1) * image.height < 2e9, "png: image of ", image.width,
             "x", image.height, " is too large to encode");
  const bool swap_red_blue = image.bgr_order && image.channels >= 3;

  // Filtered rows, each led by its filter type, as deflate's input.
  std::vector<uint8_t> filtered(static_cast<size_t>(image.height) * (row_bytes + 1));
  std::vector<uint8_t> previous(row_bytes, 0), current(row_bytes), sub(row_bytes), up(row_bytes);
  for (int y = 0; y < image.height; ++y) {
    // The row in PNG's sample order: RGB, big-endian 16-bit samples.
    const uint8_t* source = image.pixels + static_cast<size_t>(y) * stride;
    std::memcpy(current.data(), source, row_bytes);
    if (swap_red_blue) {
      for (size_t p = 0; p < row_bytes; p += pixel_bytes) {
        for (size_t b = 0; b < sample_bytes; ++b) {
          std::swap(current[p + b], current[p + 2 * sample_bytes + b]);
        }
      }
    }
    if (sample_bytes == 2) {
      uint16_t probe = 1;
      uint8_t first;
      std::memcpy(&first, &probe, 1);
      if (first == 1) {
        for (size_t i = 0; i < row_bytes; i += 2) {
          std::swap(current[i], current[i + 1]);
        }
      }
    }
    for (size_t i = 0; i < row_bytes; ++i) {
      sub[i] = static_cast<uint8_t>(current[i] - (i >= pixel_bytes ? current[i - pixel_bytes] : 0));
      up[i] = static_cast<uint8_t>(current[i] - previous[i]);
    }
    const std::array<uint64_t, 3> costs = {Cost(current.data(), row_bytes),
                                           Cost(sub.data(), row_bytes), Cost(up.data(), row_bytes)};
    const int type = static_cast<int>(std::min_element(costs.begin(), costs.end()) - costs.begin());
    const uint8_t* chosen = type == 0 ? current.data() : type == 1 ? sub.data() : up.data();
    uint8_t* out_row = filtered.data() + static_cast<size_t>(y) * (row_bytes + 1);
    out_row[0] = static_cast<uint8_t>(type);  // 0 None, 1 Sub, 2 Up
    std::memcpy(out_row + 1, chosen, row_bytes);
    previous.swap(current);
  }

  z_stream stream{};
  BIPM_CHECK(deflateInit2(&stream, 1, Z_DEFLATED, 15, 8, Z_RLE) == Z_OK, "png: deflateInit failed");
  std::vector<uint8_t> compressed(deflateBound(&stream, static_cast<uLong>(filtered.size())));
  stream.next_in = filtered.data();
  stream.avail_in = static_cast<uInt>(filtered.size());
  stream.next_out = compressed.data();
  stream.avail_out = static_cast<uInt>(compressed.size());
  const int status = deflate(&stream, Z_FINISH);
  const size_t compressed_size = stream.total_out;
  deflateEnd(&stream);
  BIPM_CHECK(status == Z_STREAM_END, "png: deflate failed (", status, ")");

  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  png.reserve(compressed_size + 64);
  std::vector<uint8_t> header;
  PutUint32(&header, static_cast<uint32_t>(image.width));
  PutUint32(&header, static_cast<uint32_t>(image.height));
  static const uint8_t kColourType[5] = {0, 0, 4, 2, 6};
  header.push_back(static_cast<uint8_t>(image.bit_depth));
  header.push_back(kColourType[image.channels]);
  header.insert(header.end(), {0, 0, 0});  // deflate, adaptive filtering, no interlace
  PutChunk(&png, "IHDR", header.data(), header.size());
  PutChunk(&png, "IDAT", compressed.data(), compressed_size);
  PutChunk(&png, "IEND", nullptr, 0);
  return png;
}

}  // namespace bipm
