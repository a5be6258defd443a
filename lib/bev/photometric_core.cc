#include "bev/photometric_core.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/error.h"

namespace bipm {

int NoiseBin(float grey) {
  return std::clamp(static_cast<int>(grey * kNoiseBins), 0, kNoiseBins - 1);
}

// Noise level function: sensor noise grows with brightness (shot noise), so
// one sigma per image would be dominated by black, clipped areas at night.
// Per brightness bin, Immerkaer's estimate made robust: the kernel
// [1 -2 1; -2 4 -2; 1 -2 1] cancels smooth image content, its response to
// white noise of sigma s has sigma 6 s, and the median of |response|
// (x 1.4826) ignores the edges of markings. Fine texture raises it a little,
// which only makes selection stricter. Clipped pixels (0 or 1 nearby) and
// unusable ones do not count; bins with too few pixels take the nearest
// populated bin's value.
NoiseLevels EstimateNoiseLevels(const cv::Mat& grey, const cv::Mat& mask) {
  static const cv::Mat kernel = (cv::Mat_<float>(3, 3) << 1, -2, 1, -2, 4, -2, 1, -2, 1);
  cv::Mat response, low, high;
  cv::filter2D(grey, response, CV_32F, kernel);
  cv::erode(grey, low, cv::Mat());
  cv::dilate(grey, high, cv::Mat());
  std::vector<float> values[kNoiseBins];
  for (int v = 1; v + 1 < grey.rows; v += 2) {
    const float* g = grey.ptr<float>(v);
    const float* row = response.ptr<float>(v);
    const float* lo = low.ptr<float>(v);
    const float* hi = high.ptr<float>(v);
    const uint8_t* ok = mask.ptr<uint8_t>(v);
    for (int u = 1; u + 1 < grey.cols; u += 2) {
      if (!ok[u] || lo[u] <= 1.0f / 255.0f || hi[u] >= 254.0f / 255.0f) continue;
      values[NoiseBin(g[u])].push_back(std::abs(row[u]));
    }
  }
  constexpr size_t kMinPixels = 200;
  NoiseLevels levels;
  levels.fill(-1.f);
  for (int b = 0; b < kNoiseBins; ++b) {
    auto& bin = values[b];
    if (bin.size() < kMinPixels) continue;
    auto middle = bin.begin() + bin.size() / 2;
    std::nth_element(bin.begin(), middle, bin.end());
    levels[b] = static_cast<float>(1.4826 * *middle / 6.0);
  }
  NoiseLevels filled = levels;
  for (int b = 0; b < kNoiseBins; ++b) {
    if (levels[b] >= 0.f) continue;
    filled[b] = 0.f;
    for (int d = 1; d < kNoiseBins; ++d) {
      if (b - d >= 0 && levels[b - d] >= 0.f) {
        filled[b] = levels[b - d];
        break;
      }
      if (b + d < kNoiseBins && levels[b + d] >= 0.f) {
        filled[b] = levels[b + d];
        break;
      }
    }
  }
  return filled;
}

cv::Mat GradientMagnitude(const cv::Mat& grey) {
  cv::Mat gx, gy, magnitude;
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3, 1.0 / 8.0);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3, 1.0 / 8.0);
  cv::magnitude(gx, gy, magnitude);
  return magnitude;
}

std::unique_ptr<ceres::LossFunction> MakeRobustLoss(const std::string& name, double scale) {
  BIPM_CHECK(name == "cauchy" || name == "huber", "robust loss must be cauchy|huber, got '", name,
             "'");
  if (name == "huber") return std::make_unique<ceres::HuberLoss>(scale);
  return std::make_unique<ceres::CauchyLoss>(scale);
}

double RobustCost(ceres::Problem* problem) {
  double cost = 0;
  problem->Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr, nullptr, nullptr);
  return cost;
}

double RawRms(ceres::Problem* problem) {
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.apply_loss_function = false;
  double cost = 0;
  problem->Evaluate(evaluate, &cost, nullptr, nullptr, nullptr);
  const int n = problem->NumResiduals();
  return n > 0 ? std::sqrt(2.0 * cost / n) : 0.0;
}

}  // namespace bipm
