#include "image/bayer.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace bipm {
namespace {

// VNG: the largest output shift looked for, and the mirrored margin (even, > shift + 2).
constexpr int kVngMaxShift = 3;
constexpr int kVngPad = 6;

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

}  // namespace bipm
