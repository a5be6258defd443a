// Bayer mosaics and their demosaicing, for every stage that reads or
// renders camera frames (robotcar's readers, synth's renderer, bev).
#pragma once

#include <opencv2/core.hpp>
#include <string>

namespace bipm {

// Named by the colours of the top-left 2x2 block, row by row (the usual
// convention; OpenCV's COLOR_Bayer* codes name a different 2x2 block).
enum class BayerPattern { kGBRG, kRGGB, kBGGR, kGRBG };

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

}  // namespace bipm
