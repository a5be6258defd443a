#include "robotcar/image.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/error.h"
#include "core/files.h"
#include "core/png.h"

namespace bipm {
namespace {

constexpr std::array<uint8_t, 8> kPngSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
// A PNG larger than this is not a camera frame (a 1280x960 frame is ~1 MB).
constexpr uintmax_t kMaxPngFileBytes = 256ull * 1024 * 1024;

uint32_t ReadBigEndian32(const uint8_t* bytes) {
  return (uint32_t{bytes[0]} << 24) | (uint32_t{bytes[1]} << 16) | (uint32_t{bytes[2]} << 8) |
         uint32_t{bytes[3]};
}

PngHeader ParsePngHeader(const std::string& file, const uint8_t* bytes, size_t size) {
  if (size < 33) throw InputError(file, Concat("not a PNG image (only ", size, " bytes)"));
  if (!std::equal(kPngSignature.begin(), kPngSignature.end(), bytes)) {
    throw InputError(file, "not a PNG image (bad signature)");
  }
  if (ReadBigEndian32(bytes + 8) != 13 || std::string(bytes + 12, bytes + 16) != "IHDR") {
    throw InputError(file, "corrupt PNG (first chunk is not a 13-byte IHDR)");
  }
  const uint32_t width = ReadBigEndian32(bytes + 16);
  const uint32_t height = ReadBigEndian32(bytes + 20);
  if (width == 0 || height == 0 || width > static_cast<uint32_t>(kMaxImageSide) ||
      height > static_cast<uint32_t>(kMaxImageSide) ||
      static_cast<int64_t>(width) * height > kMaxImagePixels) {
    throw InputError(file,
                     Concat("PNG header claims ", width, "x", height, " pixels; refusing (limit ",
                            kMaxImageSide, " per side, ", kMaxImagePixels, " pixels)"));
  }
  PngHeader header;
  header.width = static_cast<int>(width);
  header.height = static_cast<int>(height);
  header.bit_depth = bytes[24];
  header.color_type = bytes[25];
  return header;
}

std::vector<uint8_t> ReadImageFile(const std::filesystem::path& png) {
  const std::string file = png.string();
  std::error_code ec;
  if (!std::filesystem::exists(png, ec)) throw InputError(file, "image file missing");
  if (!std::filesystem::is_regular_file(png, ec)) throw InputError(file, "not a regular file");
  const uintmax_t size = std::filesystem::file_size(png, ec);
  if (ec) throw InputError(file, "cannot stat image: " + ec.message());
  if (size > kMaxPngFileBytes) {
    throw InputError(
        file, Concat("image file is ", size, " bytes; refusing (limit ", kMaxPngFileBytes, ")"));
  }
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  std::ifstream in(png, std::ios::binary);
  if (!in) throw InputError(file, "cannot open image");
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!in) throw InputError(file, "short read of image");
  return bytes;
}

}  // namespace

BayerPattern DefaultBayerPattern(const std::string& camera_dir) {
  std::string dir = camera_dir;
  while (!dir.empty() && dir.back() == '/') dir.pop_back();
  if (dir == "stereo/centre" || dir == "stereo/left" || dir == "stereo/right") {
    return BayerPattern::kGBRG;
  }
  if (dir == "mono_left" || dir == "mono_right" || dir == "mono_rear") return BayerPattern::kRGGB;
  throw Error("no default Bayer pattern for camera directory '" + camera_dir + "'");
}

PngHeader ReadPngHeader(const std::filesystem::path& png) {
  const std::string file = png.string();
  std::error_code ec;
  if (!std::filesystem::exists(png, ec)) throw InputError(file, "image file missing");
  std::ifstream in(png, std::ios::binary);
  if (!in) throw InputError(file, "cannot open image");
  std::array<uint8_t, 33> bytes{};
  in.read(reinterpret_cast<char*>(bytes.data()), bytes.size());
  return ParsePngHeader(file, bytes.data(), static_cast<size_t>(in.gcount()));
}

cv::Mat LoadBayerMosaic(const std::filesystem::path& png, int expected_width, int expected_height) {
  const std::string file = png.string();
  const std::vector<uint8_t> bytes = ReadImageFile(png);
  const PngHeader header = ParsePngHeader(file, bytes.data(), bytes.size());
  if (header.bit_depth != 8 || header.color_type != 0) {
    throw InputError(file, Concat("expected an 8-bit single-channel Bayer PNG, got bit depth ",
                                  header.bit_depth, " colour type ", header.color_type));
  }
  if ((expected_width > 0 && header.width != expected_width) ||
      (expected_height > 0 && header.height != expected_height)) {
    throw InputError(
        file, Concat("image is ", header.width, "x", header.height,
                     " but the camera model expects ", expected_width, "x", expected_height));
  }
  cv::Mat mosaic;
  try {
    mosaic = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw InputError(file, Concat("cannot decode PNG: ", e.what()));
  }
  if (mosaic.empty()) throw InputError(file, "truncated or corrupt PNG (decoding failed)");
  if (mosaic.type() != CV_8UC1 || mosaic.cols != header.width || mosaic.rows != header.height) {
    throw InputError(file, "decoded image does not match its PNG header");
  }
  return mosaic;
}

cv::Mat LoadBayerImage(const std::filesystem::path& png, BayerPattern pattern,
                       DemosaicMethod method, int expected_width, int expected_height) {
  const cv::Mat mosaic = LoadBayerMosaic(png, expected_width, expected_height);
  if (mosaic.cols < 2 || mosaic.rows < 2) {
    throw InputError(png.string(), "image smaller than one 2x2 Bayer block");
  }
  return DemosaicBayer(mosaic, pattern, method);
}

cv::Mat LoadBayerImage(const std::filesystem::path& png, BayerPattern pattern, int expected_width,
                       int expected_height) {
  return LoadBayerImage(png, pattern, kDefaultDemosaicMethod, expected_width, expected_height);
}

}  // namespace bipm
