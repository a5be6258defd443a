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
// VNG: the largest output shift looked for, and the mirrored margin (even, > shift + 2).
constexpr int kVngMaxShift = 3;
constexpr int kVngPad = 6;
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

int OpencvBayerCode(BayerPattern pattern, DemosaicMethod method) {
  // OpenCV names a pattern by the second row's second and third pixels, which
  // is the usual name of the pattern shifted by one pixel diagonally: the
  // usual RGGB is OpenCV's "BG". The _VNG and _EA codes follow the same
  // naming (OpenCV 4.6). Checked against mosaics of known images in tests.
  static constexpr int kCodes[4][3] = {
      // bilinear, VNG, edge-aware
      {cv::COLOR_BayerGR2BGR, cv::COLOR_BayerGR2BGR_VNG, cv::COLOR_BayerGR2BGR_EA},  // GBRG
      {cv::COLOR_BayerBG2BGR, cv::COLOR_BayerBG2BGR_VNG, cv::COLOR_BayerBG2BGR_EA},  // RGGB
      {cv::COLOR_BayerRG2BGR, cv::COLOR_BayerRG2BGR_VNG, cv::COLOR_BayerRG2BGR_EA},  // BGGR
      {cv::COLOR_BayerGB2BGR, cv::COLOR_BayerGB2BGR_VNG, cv::COLOR_BayerGB2BGR_EA},  // GRBG
  };
  const int p = static_cast<int>(pattern);
  const int m = static_cast<int>(method);
  BIPM_CHECK(p >= 0 && p < 4 && m >= 0 && m < 3, "demosaic: no OpenCV code for this method");
  return kCodes[p][m];
}

// OpenCV's VNG (up to 4.11, opencv/opencv#5089 and #27225) returns an image
// shifted two rows up (its row y holds the scene's row y + 2) and copies its
// border pixels. The shift is measured once on a probe mosaic, whatever the
// OpenCV version: a bright square on grey, mosaiced as GBRG.
cv::Point2i MeasureVngShift() {
  constexpr int kSize = 40;
  cv::Mat grey(kSize, kSize, CV_8UC1, cv::Scalar(60));
  grey(cv::Rect(14, 12, 10, 12)).setTo(200);
  const cv::Mat mosaic = grey.clone();  // a grey scene has the same value in every channel
  cv::Mat bgr;
  cv::cvtColor(mosaic, bgr, OpencvBayerCode(BayerPattern::kGBRG, DemosaicMethod::kVng));
  cv::Point2i best(0, 0);
  double best_error = -1;
  for (int dy = -kVngMaxShift; dy <= kVngMaxShift; ++dy)
    for (int dx = -kVngMaxShift; dx <= kVngMaxShift; ++dx) {
      // Compare output (y, x) with the scene at (y + dy, x + dx), away from the borders.
      double error = 0;
      for (int y = 8; y < kSize - 8; ++y)
        for (int x = 8; x < kSize - 8; ++x) {
          const cv::Vec3b out = bgr.at<cv::Vec3b>(y, x);
          const int truth = grey.at<uint8_t>(y + dy, x + dx);
          for (int c = 0; c < 3; ++c) error += std::abs(out[c] - truth);
        }
      if (best_error < 0 || error < best_error) {
        best_error = error;
        best = {dx, dy};
      }
    }
  return best;
}

// VNG in place: the mosaic mirrored by kVngPad pixels on every side (an even
// number, so the colour phase stays), demosaiced, and the crop that puts each
// scene point back at its pixel; the copied borders fall into the margin.
cv::Mat DemosaicVng(const cv::Mat& mosaic, BayerPattern pattern) {
  static const cv::Point2i shift = MeasureVngShift();
  cv::Mat padded, bgr;
  cv::copyMakeBorder(mosaic, padded, kVngPad, kVngPad, kVngPad, kVngPad, cv::BORDER_REFLECT_101);
  cv::cvtColor(padded, bgr, OpencvBayerCode(pattern, DemosaicMethod::kVng));
  return bgr(cv::Rect(kVngPad - shift.x, kVngPad - shift.y, mosaic.cols, mosaic.rows)).clone();
}

// The colours of the top-left 2x2 block, row by row, as BGR channel indices.
std::array<int, 4> BlockChannels(BayerPattern pattern) {
  const std::string name = BayerPatternName(pattern);
  std::array<int, 4> channels{};
  for (int i = 0; i < 4; ++i) channels[i] = name[i] == 'B' ? 0 : name[i] == 'G' ? 1 : 2;
  return channels;
}

// Malvar, He and Cutler, "High-quality linear interpolation for demosaicing
// of Bayer-patterned color images" (ICASSP 2004): bilinear interpolation
// corrected by the Laplacian of the channel that was sampled at the pixel,
// with the paper's gains (alpha 1/2, beta 5/8, gamma 3/4). Four 5x5 kernels,
// here in integer units of 1/16 (x = the pixel, cross1/cross2 = the sum of
// its four axis neighbours at distance 1/2, diag = the four diagonal ones,
// row1/row2 and col1/col2 = the two at distance 1/2 along the row/column):
//   green at red/blue:                 8x + 4 cross1 - 2 cross2
//   red/blue at green, colour in row:  10x + 8 row1 - 2 diag - 2 row2 + col2
//   the same, colour in column:        10x + 8 col1 - 2 diag - 2 col2 + row2
//   red at blue, blue at red:          12x + 4 diag - 3 cross2
// One pass over the 8-bit mosaic, mirrored by two pixels without repeating
// the edge (BORDER_REFLECT_101), which keeps every pixel's colour phase.
cv::Mat DemosaicMalvar(const cv::Mat& mosaic, BayerPattern pattern) {
  cv::Mat padded;
  cv::copyMakeBorder(mosaic, padded, 2, 2, 2, 2, cv::BORDER_REFLECT_101);
  const std::array<int, 4> block = BlockChannels(pattern);
  const ptrdiff_t s = static_cast<ptrdiff_t>(padded.step[0]);
  const auto to8 = [](int sixteenths) {
    return static_cast<uint8_t>(std::clamp((sixteenths + 8) >> 4, 0, 255));
  };
  cv::Mat bgr(mosaic.size(), CV_8UC3);
  for (int v = 0; v < mosaic.rows; ++v) {
    const uint8_t* row = padded.ptr<uint8_t>(v + 2) + 2;
    uint8_t* out = bgr.ptr<uint8_t>(v);
    for (int u = 0; u < mosaic.cols; ++u) {
      const uint8_t* q = row + u;
      const int phase = (v & 1) * 2 + (u & 1);
      const int own = block[phase];
      const int x = q[0];
      const int row1 = q[-1] + q[1], col1 = q[-s] + q[s];
      const int row2 = q[-2] + q[2], col2 = q[-2 * s] + q[2 * s];
      const int diag = q[-s - 1] + q[-s + 1] + q[s - 1] + q[s + 1];
      uint8_t* o = out + 3 * u;
      o[own] = static_cast<uint8_t>(x);
      if (own == 1) {
        // Green: its row neighbours have the colour of the other pixel of its block row.
        const int row_colour = block[phase ^ 1];
        o[row_colour] = to8(10 * x + 8 * row1 - 2 * diag - 2 * row2 + col2);
        o[2 - row_colour] = to8(10 * x + 8 * col1 - 2 * diag - 2 * col2 + row2);
      } else {
        o[1] = to8(8 * x + 4 * (row1 + col1) - 2 * (row2 + col2));
        o[2 - own] = to8(12 * x + 4 * diag - 3 * (row2 + col2));
      }
    }
  }
  return bgr;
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

BayerPattern ParseBayerPattern(const std::string& name) {
  std::string upper = name;
  std::transform(upper.begin(), upper.end(), upper.begin(),
                 [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  if (upper == "GBRG") return BayerPattern::kGBRG;
  if (upper == "RGGB") return BayerPattern::kRGGB;
  if (upper == "BGGR") return BayerPattern::kBGGR;
  if (upper == "GRBG") return BayerPattern::kGRBG;
  throw Error("unknown Bayer pattern '" + name + "' (expected GBRG, RGGB, BGGR or GRBG)");
}

std::string BayerPatternName(BayerPattern pattern) {
  switch (pattern) {
    case BayerPattern::kGBRG:
      return "GBRG";
    case BayerPattern::kRGGB:
      return "RGGB";
    case BayerPattern::kBGGR:
      return "BGGR";
    case BayerPattern::kGRBG:
      return "GRBG";
  }
  return "?";
}

DemosaicMethod ParseDemosaicMethod(const std::string& name) {
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "bilinear") return DemosaicMethod::kBilinear;
  if (lower == "vng") return DemosaicMethod::kVng;
  if (lower == "edge-aware" || lower == "ea") return DemosaicMethod::kEdgeAware;
  if (lower == "malvar") return DemosaicMethod::kMalvar;
  throw Error("unknown demosaicing method '" + name +
              "' (expected bilinear, vng, edge-aware or malvar)");
}

std::string DemosaicMethodName(DemosaicMethod method) {
  switch (method) {
    case DemosaicMethod::kBilinear:
      return "bilinear";
    case DemosaicMethod::kVng:
      return "vng";
    case DemosaicMethod::kEdgeAware:
      return "edge-aware";
    case DemosaicMethod::kMalvar:
      return "malvar";
  }
  return "?";
}

cv::Mat DemosaicBayer(const cv::Mat& mosaic, BayerPattern pattern, DemosaicMethod method) {
  BIPM_CHECK(mosaic.type() == CV_8UC1, "demosaic: expected an 8-bit single-channel mosaic");
  BIPM_CHECK(mosaic.cols >= 2 && mosaic.rows >= 2, "demosaic: mosaic must be at least 2x2");
  if (method == DemosaicMethod::kMalvar) return DemosaicMalvar(mosaic, pattern);
  if (method == DemosaicMethod::kVng) return DemosaicVng(mosaic, pattern);
  cv::Mat bgr;
  cv::cvtColor(mosaic, bgr, OpencvBayerCode(pattern, method));
  return bgr;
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
