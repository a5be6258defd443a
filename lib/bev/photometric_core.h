// Photometric building blocks shared by the road-plane self-calibration
// (lib/calib/photometric.h) and the per-view pose refinement of the label
// builder (lib/bev/view_refine.h): gradient magnitude, a brightness-dependent
// noise estimate (texture vs sensor noise), the robust loss and the costs of
// a Ceres problem. Lives in bev, the lower of the two layers, so both use one
// copy.
#pragma once

#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <string>

namespace ceres {
class LossFunction;
class Problem;
}  // namespace ceres

namespace bipm {

// Sensor noise sigma per brightness bin of [0, 1] grey levels.
constexpr int kNoiseBins = 16;
using NoiseLevels = std::array<float, kNoiseBins>;

int NoiseBin(float grey);

// Noise level function of a CV_32FC1 [0, 1] image over the nonzero pixels of
// mask (CV_8UC1, same size): Immerkaer's estimate made robust, per brightness
// bin; bins with too few pixels take the nearest populated bin's value.
NoiseLevels EstimateNoiseLevels(const cv::Mat& grey, const cv::Mat& mask);

// |Sobel gradient| / 8 of a CV_32FC1 image: grey levels per pixel.
cv::Mat GradientMagnitude(const cv::Mat& grey);

// "cauchy" or "huber" with the given scale (grey levels); throws otherwise.
std::unique_ptr<ceres::LossFunction> MakeRobustLoss(const std::string& name, double scale);

// Cost (0.5 * sum of robustified squares) of a problem at its current values.
double RobustCost(ceres::Problem* problem);
// RMS of the raw (non-robustified) residuals.
double RawRms(ceres::Problem* problem);

}  // namespace bipm
