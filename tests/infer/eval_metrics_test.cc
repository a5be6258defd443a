// Per-band figures of one pair (lib/infer/eval_metrics.h) against values
// computed by hand.
#include "infer/eval_metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace bipm {
namespace {

// An 8x2 pair, two bands of 4 rows (band 0 = rows 4..7, the nearest).
struct BandPair {
  EvalImages images;
  MetricSettings settings;
};

BandPair MakeBandPair() {
  BandPair p;
  EvalImages& im = p.images;
  im.gt = cv::Mat(8, 2, CV_8UC3, cv::Scalar(100, 100, 100));
  im.ipm = im.gt.clone();  // identical to the ground truth: PSNR 100
  im.label = im.gt.clone();
  im.front = cv::Mat(8, 2, CV_8UC3, cv::Scalar(50, 50, 50));
  im.mask = cv::Mat(8, 2, CV_8U, cv::Scalar(255));
  im.generated = im.gt.clone();
  // Band 1 (rows 0..3): +5 in every channel on the covered cells.
  im.generated.rowRange(0, 4).setTo(cv::Scalar(105, 105, 105));
  // Band 0 (rows 4..7): +10 in every channel...
  im.generated.rowRange(4, 8).setTo(cv::Scalar(110, 110, 110));
  // ... but two of its cells are not covered and are off by 155: ignored.
  im.mask.at<uint8_t>(6, 0) = 0;
  im.mask.at<uint8_t>(7, 1) = 0;
  im.generated.at<cv::Vec3b>(6, 0) = cv::Vec3b(255, 255, 255);
  im.generated.at<cv::Vec3b>(7, 1) = cv::Vec3b(255, 255, 255);
  // The label: -20 in band 0 (one channel only: MSE 400 / 3), exact in band 1.
  for (int r = 4; r < 8; ++r) {
    for (int c = 0; c < 2; ++c) im.label.at<cv::Vec3b>(r, c)[1] = 80;
  }
  p.settings.bands = MakeEvalBands(8, 2);
  p.settings.paint_threshold = 170;
  p.settings.paint_contrast = 25;
  p.settings.has_gt = true;
  return p;
}

TEST(EvalMetrics, PsnrPerBandAgainstGroundTruthByHand) {
  const BandPair p = MakeBandPair();
  ASSERT_EQ(p.settings.bands[0].row_begin, 4);
  ASSERT_EQ(p.settings.bands[1].row_end, 4);
  EvalRecord record;
  MeasurePair(p.images, p.settings, &record);
  ASSERT_EQ(record.band_values.count("generated.psnr"), 1u);
  const std::vector<double>& gen = record.band_values.at("generated.psnr");
  ASSERT_EQ(gen.size(), 2u);
  // Band 0: MSE 10^2 = 100 over its 6 covered cells -> 10 log10(255^2 / 100).
  EXPECT_NEAR(gen[0], 28.130803608679102, 1e-9);
  // Band 1: MSE 25 -> 10 log10(255^2 / 25).
  EXPECT_NEAR(gen[1], 34.151403521958725, 1e-9);
  const std::vector<double>& ipm = record.band_values.at("ipm.psnr");
  EXPECT_EQ(ipm[0], 100.0);  // identical
  EXPECT_EQ(ipm[1], 100.0);
  const std::vector<double>& label = record.band_values.at("label.psnr");
  // Band 0: one channel of three off by 20 -> MSE 400 / 3.
  EXPECT_NEAR(label[0], 10 * std::log10(255.0 * 255.0 * 3 / 400), 1e-9);
  EXPECT_EQ(label[1], 100.0);
  // The aggregate PSNR over the whole mask: (6 * 100 + 8 * 25) / 14 cells.
  EXPECT_NEAR(record.values.at("generated_vs_gt.psnr"),
              10 * std::log10(255.0 * 255.0 * 14 / (6 * 100 + 8 * 25)), 1e-9);
}

TEST(EvalMetrics, PsnrPerBandNeedsGroundTruthAndCoverage) {
  BandPair p = MakeBandPair();
  p.images.mask.rowRange(0, 4).setTo(0);  // band 1 not covered at all
  EvalRecord record;
  MeasurePair(p.images, p.settings, &record);
  EXPECT_TRUE(std::isnan(record.band_values.at("generated.psnr")[1]));
  EXPECT_NEAR(record.band_values.at("generated.psnr")[0], 28.130803608679102, 1e-9);

  p.settings.has_gt = false;
  p.images.gt.release();
  EvalRecord without;
  MeasurePair(p.images, p.settings, &without);
  EXPECT_EQ(without.band_values.count("generated.psnr"), 0u);
  EXPECT_EQ(without.band_values.count("ipm.psnr"), 0u);
  EXPECT_EQ(without.band_values.count("generated.sharpness"), 1u);
}

TEST(EvalMetrics, MeanL1OverTheMaskByHand) {
  const BandPair p = MakeBandPair();
  EvalRecord record;
  MeasurePair(p.images, p.settings, &record);
  // 8 cells off by 5 and 6 covered cells off by 10 in every channel.
  EXPECT_NEAR(record.values.at("generated_vs_gt.l1"), (8 * 5.0 + 6 * 10.0) / 14, 1e-12);
  // One channel off by 20 on the 6 covered cells of band 0, exact in band 1.
  EXPECT_NEAR(record.values.at("label_vs_gt.l1"), 6 * 20.0 / (3 * 14), 1e-12);
  EXPECT_EQ(record.values.at("ipm_vs_gt.l1"), 0.0);
}

// SSIM as Wang et al. (2004) define it, written out: per pixel, the means,
// variances and covariance under a normalised 11x11 Gaussian window (sigma
// 1.5), the image mirrored at its edges (edge pixel repeated), K1 0.01, K2
// 0.03, L 255; the mean of the map over the mask.
double ReferenceSsim(const std::vector<double>& x, const std::vector<double>& y, int rows, int cols,
                     const cv::Mat& mask) {
  double w[11], total = 0.0;
  for (int k = 0; k < 11; ++k) total += w[k] = std::exp(-(k - 5) * (k - 5) / (2 * 1.5 * 1.5));
  for (double& v : w) v /= total;
  auto mirror = [](int i, int n) {
    while (i < 0 || i >= n) i = i < 0 ? -i - 1 : 2 * n - i - 1;
    return i;
  };
  const double c1 = (0.01 * 255) * (0.01 * 255), c2 = (0.03 * 255) * (0.03 * 255);
  double sum = 0.0;
  int n = 0;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      if (!mask.at<uint8_t>(r, c)) continue;
      double mx = 0, my = 0, xx = 0, yy = 0, xy = 0;
      for (int i = -5; i <= 5; ++i) {
        for (int j = -5; j <= 5; ++j) {
          const int k = mirror(r + i, rows) * cols + mirror(c + j, cols);
          const double g = w[i + 5] * w[j + 5];
          mx += g * x[k], my += g * y[k];
          xx += g * x[k] * x[k], yy += g * y[k] * y[k], xy += g * x[k] * y[k];
        }
      }
      const double sxx = xx - mx * mx, syy = yy - my * my, sxy = xy - mx * my;
      sum += (2 * mx * my + c1) * (2 * sxy + c2) / ((mx * mx + my * my + c1) * (sxx + syy + c2));
      ++n;
    }
  }
  return sum / n;
}

// Grey images (B = G = R, so the grey conversion is exact), a textured
// ground truth and a noisy, dimmed copy, half the grid covered.
TEST(EvalMetrics, SsimMatchesTheDefinitionWrittenOut) {
  const int rows = 24, cols = 20;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> level(20, 235), noise(-12, 12);
  std::vector<double> x(rows * cols), y(rows * cols);
  BandPair p = MakeBandPair();
  EvalImages& im = p.images;
  im.gt.create(rows, cols, CV_8UC3);
  im.generated.create(rows, cols, CV_8UC3);
  im.mask = cv::Mat(rows, cols, CV_8U, cv::Scalar(0));
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const int a = (r / 3 + c / 4) % 2 ? level(rng) : 128;
      const int b = std::clamp(static_cast<int>(0.8 * a) + noise(rng), 0, 255);
      im.gt.at<cv::Vec3b>(r, c) = cv::Vec3b(a, a, a);
      im.generated.at<cv::Vec3b>(r, c) = cv::Vec3b(b, b, b);
      x[r * cols + c] = b, y[r * cols + c] = a;
      if (c < cols / 2 + r / 4) im.mask.at<uint8_t>(r, c) = 255;
    }
  }
  im.ipm = im.gt.clone();
  im.label = im.gt.clone();
  im.front = cv::Mat(rows, cols, CV_8UC3, cv::Scalar(50, 50, 50));
  p.settings.bands = MakeEvalBands(rows, 2);
  EvalRecord record;
  MeasurePair(im, p.settings, &record);
  const double expected = ReferenceSsim(x, y, rows, cols, im.mask);
  EXPECT_GT(expected, 0.2);  // a real, partial similarity
  EXPECT_LT(expected, 0.95);
  EXPECT_NEAR(record.values.at("generated_vs_gt.ssim"), expected, 1e-6);
  EXPECT_NEAR(record.values.at("ipm_vs_gt.ssim"), 1.0, 1e-12);
}

}  // namespace
}  // namespace bipm
