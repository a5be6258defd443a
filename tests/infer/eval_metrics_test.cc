// Per-band figures of one pair (lib/infer/eval_metrics.h) against values
// computed by hand.
#include "infer/eval_metrics.h"

#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace bipm
