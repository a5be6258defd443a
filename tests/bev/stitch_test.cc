// Fusion policies and exposure compensation on synthetic per-frame views.
#include "bev/stitch.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "core/error.h"

namespace bipm {
namespace {

constexpr int kRows = 40, kCols = 30;

// A textured "road": deterministic, with enough contrast for gain estimation.
cv::Mat Texture(uint32_t seed = 7) {
  cv::Mat bgr(kRows, kCols, CV_32FC3);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> dist(40.f, 200.f);
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) bgr.at<cv::Vec3f>(r, c) = {dist(rng), dist(rng), dist(rng)};
  return bgr;
}

BevView MakeView(int offset, const cv::Mat& bgr, float density, cv::Rect seen) {
  BevView view;
  view.frame_offset = offset;
  view.time_offset = offset;  // one robust bin per view
  view.bgr = bgr.clone();
  view.valid = cv::Mat(kRows, kCols, CV_8UC1, cv::Scalar(0));
  view.valid(seen).setTo(255);
  view.density = cv::Mat(kRows, kCols, CV_32FC1, cv::Scalar(density));
  return view;
}

TEST(FusionPolicy, ParseAndName) {
  for (auto p :
       {FusionPolicy::kLatest, FusionPolicy::kBest, FusionPolicy::kRobust, FusionPolicy::kFused})
    EXPECT_EQ(ParseFusionPolicy(FusionPolicyName(p)), p);
  EXPECT_THROW(ParseFusionPolicy("median"), Error);
}

TEST(StitchOptions, ValidateRejectsBadValues) {
  StitchOptions options;
  EXPECT_NO_THROW(options.Validate());
  options.robust_views = 1;
  EXPECT_THROW(options.Validate(), Error);
  options = StitchOptions();
  options.max_gain = 0.5;
  EXPECT_THROW(options.Validate(), Error);
}

TEST(LabelStitcher, LatestOverwritesAndRecordsProvenance) {
  StitchOptions options;
  options.policy = FusionPolicy::kLatest;
  options.exposure_compensation = false;
  LabelStitcher stitcher(kRows, kCols, options);
  const cv::Mat a(kRows, kCols, CV_32FC3, cv::Scalar(10, 20, 30));
  const cv::Mat b(kRows, kCols, CV_32FC3, cv::Scalar(100, 110, 120));
  stitcher.Add(MakeView(0, a, 5.f, cv::Rect(0, 20, kCols, 20)));  // near half
  stitcher.Add(MakeView(3, b, 1.f, cv::Rect(0, 10, kCols, 20)));  // overlaps rows 20..29
  const StitchResult result = stitcher.Finish();
  EXPECT_EQ(result.provenance.at<uint16_t>(35, 5), 0);
  EXPECT_EQ(result.provenance.at<uint16_t>(25, 5), 3);  // later frame wins despite density
  EXPECT_EQ(result.provenance.at<uint16_t>(15, 5), 3);
  EXPECT_EQ(result.provenance.at<uint16_t>(5, 5), kNoProvenance);
  EXPECT_EQ(result.label.at<cv::Vec3b>(25, 5), cv::Vec3b(100, 110, 120));
  EXPECT_EQ(result.label.at<cv::Vec3b>(5, 5), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(result.coverage.at<uint8_t>(5, 5), 0);
  EXPECT_EQ(result.coverage.at<uint8_t>(15, 5), 255);
  EXPECT_DOUBLE_EQ(result.coverage_fraction, 30.0 / 40.0);
  EXPECT_EQ(result.frames_used, 2);
  // Mean density over covered cells: 10 rows of density 5, 20 rows of 1.
  EXPECT_NEAR(result.mean_density, (10 * 5.0 + 20 * 1.0) / 30.0, 1e-9);
}

TEST(LabelStitcher, BestKeepsDensestView) {
  StitchOptions options;
  options.policy = FusionPolicy::kBest;
  options.exposure_compensation = false;
  LabelStitcher stitcher(kRows, kCols, options);
  const cv::Mat a(kRows, kCols, CV_32FC3, cv::Scalar(10, 20, 30));
  const cv::Mat b(kRows, kCols, CV_32FC3, cv::Scalar(100, 110, 120));
  stitcher.Add(MakeView(0, a, 5.f, cv::Rect(0, 20, kCols, 20)));
  stitcher.Add(MakeView(1, b, 1.f, cv::Rect(0, 10, kCols, 20)));
  const StitchResult result = stitcher.Finish();
  EXPECT_EQ(result.provenance.at<uint16_t>(25, 5), 0);
  EXPECT_EQ(result.provenance.at<uint16_t>(15, 5), 1);
  EXPECT_FLOAT_EQ(result.density.at<float>(25, 5), 5.f);
}

// Runs one policy over views of constant colours `values` with `densities`.
cv::Vec3b FuseConstantViews(FusionPolicy policy, const std::vector<double>& values,
                            const std::vector<float>& densities, int* frames_used = nullptr) {
  StitchOptions options;
  options.policy = policy;
  options.exposure_compensation = false;
  LabelStitcher stitcher(kRows, kCols, options);
  for (size_t k = 0; k < values.size(); ++k) {
    stitcher.Add(MakeView(static_cast<int>(k),
                          cv::Mat(kRows, kCols, CV_32FC3, cv::Scalar::all(values[k])), densities[k],
                          cv::Rect(0, 0, kCols, kRows)));
  }
  const StitchResult result = stitcher.Finish();
  if (frames_used) *frames_used = result.frames_used;
  return result.label.at<cv::Vec3b>(7, 9);
}

TEST(LabelStitcher, AveragingPoliciesKeepAValueSeenIdenticallyByEveryView) {
  for (FusionPolicy policy : {FusionPolicy::kFused, FusionPolicy::kRobust}) {
    for (int n : {1, 2, 3, 6, 9}) {
      const std::vector<double> values(n, 117.0);
      std::vector<float> densities;
      for (int k = 0; k < n; ++k) densities.push_back(1.f + 0.3f * k);
      EXPECT_EQ(FuseConstantViews(policy, values, densities), cv::Vec3b(117, 117, 117))
          << FusionPolicyName(policy) << " n=" << n;
    }
  }
}

TEST(LabelStitcher, FusedIsTheDensityWeightedMeanOfTheConsistentViewsNearTheBest) {
  // Views (value, density): 100 @ 4, 110 @ 3, 106 @ 2.5 are consistent and
  // dense enough (>= 0.5 * 4); 200 @ 3.5 is an outlier (a mover); 130 @ 1 is
  // too coarse (and inconsistent anyway); 103 @ 1.5 is consistent but coarse.
  const std::vector<double> values = {130, 106, 110, 200, 103, 100};
  const std::vector<float> densities = {1.f, 2.5f, 3.f, 3.5f, 1.5f, 4.f};
  StitchOptions defaults;
  ASSERT_EQ(defaults.fusion_density_ratio, 0.5);
  const double expected = (100 * 4.0 + 110 * 3.0 + 106 * 2.5) / (4.0 + 3.0 + 2.5);
  ASSERT_EQ(cv::saturate_cast<uint8_t>(expected), 105);
  int used = 0;
  const cv::Vec3b fused = FuseConstantViews(FusionPolicy::kFused, values, densities, &used);
  EXPECT_EQ(fused, cv::Vec3b::all(cv::saturate_cast<uint8_t>(expected)));
  EXPECT_EQ(used, 3);
  // The densest view alone (best) is further from the mean of the views.
  EXPECT_EQ(FuseConstantViews(FusionPolicy::kBest, values, densities), cv::Vec3b::all(100));
}

TEST(LabelStitcher, AnOutlierViewIsVotedOutEvenWhenItIsTheDensest) {
  // robust: the medoid of the bins is road, so the dense bright view (a car
  // at the moment the cell is closest) drops out; the rest are averaged.
  const std::vector<double> values = {90, 92, 88, 91, 240};
  const std::vector<float> densities = {2.f, 2.2f, 2.4f, 2.6f, 3.f};
  const double expected = (90 * 2.0 + 92 * 2.2 + 88 * 2.4 + 91 * 2.6) / (2.0 + 2.2 + 2.4 + 2.6);
  EXPECT_EQ(FuseConstantViews(FusionPolicy::kRobust, values, densities),
            cv::Vec3b::all(cv::saturate_cast<uint8_t>(expected)));
  EXPECT_EQ(FuseConstantViews(FusionPolicy::kLatest, values, densities), cv::Vec3b::all(240));
}

TEST(LabelStitcher, RobustDropsMinorityOutliersLatestKeepsThem) {
  const cv::Mat road = Texture();
  // Five views of the same road; a bright "car" sits in views 2 and 4 (the
  // last one) over a block of cells, as an object moving through the grid.
  const cv::Rect car(10, 10, 8, 12);
  auto run = [&](FusionPolicy policy) {
    StitchOptions options;
    options.policy = policy;
    options.exposure_compensation = false;
    LabelStitcher stitcher(kRows, kCols, options);
    for (int k = 0; k < 5; ++k) {
      cv::Mat bgr = road.clone();
      if (k == 2 || k == 4) bgr(car).setTo(cv::Scalar(250, 250, 250));
      stitcher.Add(MakeView(k, bgr, 1.f + 0.1f * k, cv::Rect(0, 0, kCols, kRows)));
    }
    return stitcher.Finish();
  };
  const StitchResult latest = run(FusionPolicy::kLatest);
  const StitchResult robust = run(FusionPolicy::kRobust);
  cv::Mat road8;
  road.convertTo(road8, CV_8UC3);
  int latest_car = 0, robust_car = 0;
  for (int r = car.y; r < car.y + car.height; ++r)
    for (int c = car.x; c < car.x + car.width; ++c) {
      latest_car += latest.label.at<cv::Vec3b>(r, c) == cv::Vec3b(250, 250, 250);
      robust_car += robust.label.at<cv::Vec3b>(r, c) == cv::Vec3b(250, 250, 250);
      EXPECT_NE(robust.provenance.at<uint16_t>(r, c), 2);
      EXPECT_NE(robust.provenance.at<uint16_t>(r, c), 4);
    }
  EXPECT_EQ(latest_car, car.area());
  EXPECT_EQ(robust_car, 0);
  // Outside the car, robust returns the (identical) road everywhere.
  EXPECT_EQ(robust.label.at<cv::Vec3b>(0, 0), road8.at<cv::Vec3b>(0, 0));
}

TEST(LabelStitcher, RobustKeepsOnlyTheDensestViews) {
  StitchOptions options;
  options.policy = FusionPolicy::kRobust;
  options.robust_views = 3;
  options.exposure_compensation = false;
  LabelStitcher stitcher(kRows, kCols, options);
  // Three weak views say 50, three dense ones say 150: only the dense count.
  for (int k = 0; k < 6; ++k) {
    const double value = k % 2 == 0 ? 50 : 150;
    const float density = k % 2 == 0 ? 1.f : 4.f;
    stitcher.Add(MakeView(k, cv::Mat(kRows, kCols, CV_32FC3, cv::Scalar::all(value)), density,
                          cv::Rect(0, 0, kCols, kRows)));
  }
  const StitchResult result = stitcher.Finish();
  EXPECT_EQ(result.label.at<cv::Vec3b>(3, 3), cv::Vec3b(150, 150, 150));
}

// robust votes with one view per time bin but averages every consistent
// close view: eight frames in three bins, alternating 95 and 105, average to
// 100; a glare frame (250) joins the extra views but not the consistent ones.
// Averaging the bin views alone gives 95, 95, 105 -> 98.
TEST(LabelStitcher, RobustAveragesEveryCloseViewNotJustOnePerBin) {
  auto fuse = [](int fusion_views) {
    StitchOptions options;
    options.policy = FusionPolicy::kRobust;
    options.robust_bin_seconds = 0.25;
    options.fusion_views = fusion_views;
    options.exposure_compensation = false;
    LabelStitcher stitcher(kRows, kCols, options);
    for (int k = 0; k < 9; ++k) {
      const double value = k == 8 ? 250 : (k % 2 == 0 ? 95 : 105);
      BevView view = MakeView(k, cv::Mat(kRows, kCols, CV_32FC3, cv::Scalar::all(value)), 2.f,
                              cv::Rect(0, 0, kCols, kRows));
      view.time_offset = 0.1 * k;
      stitcher.Add(view);
    }
    const StitchResult result = stitcher.Finish();
    EXPECT_EQ(result.frames_used, fusion_views > 0 ? 8 : 3);
    return result.label.at<cv::Vec3b>(5, 5)[1];
  };
  EXPECT_EQ(fuse(16), 100);
  EXPECT_EQ(fuse(0), 98);
}

// Views whose cell-sized samples disagree by a misregistered edge (+-20
// levels) but whose coarse vote samples agree are all averaged; a mover, which
// changes the vote sample too, stays out. Voting on the samples themselves
// keeps only the half of the views that match the medoid.
TEST(LabelStitcher, RobustVotesOnTheVoteSamples) {
  auto fuse = [](bool with_vote) {
    StitchOptions options;
    options.policy = FusionPolicy::kRobust;
    options.robust_views = 5;
    options.exposure_compensation = false;
    LabelStitcher stitcher(kRows, kCols, options);
    const double fine[5] = {80, 120, 80, 120, 250};
    const double vote[5] = {100, 100, 100, 100, 250};
    for (int k = 0; k < 5; ++k) {
      BevView view = MakeView(k, cv::Mat(kRows, kCols, CV_32FC3, cv::Scalar::all(fine[k])), 2.f,
                              cv::Rect(0, 0, kCols, kRows));
      if (with_vote) view.vote = cv::Mat(kRows, kCols, CV_32FC3, cv::Scalar::all(vote[k]));
      stitcher.Add(view);
    }
    return stitcher.Finish().label.at<cv::Vec3b>(5, 5)[1];
  };
  EXPECT_EQ(fuse(true), 100);
  const int alone = fuse(false);
  EXPECT_TRUE(alone == 80 || alone == 120) << alone;
}

TEST(ExposureGain, RecoversGainDespiteOutliers) {
  const cv::Mat reference = Texture(1);
  cv::Mat view = reference * 0.6;
  // 30 % of the cells are an object that is not in the reference.
  std::mt19937 rng(3);
  cv::Mat valid(kRows, kCols, CV_8UC1, cv::Scalar(255));
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c)
      if (rng() % 10 < 3) view.at<cv::Vec3f>(r, c) = {230.f, 20.f, 230.f};
  double gains[3];
  ASSERT_TRUE(EstimateExposureGain(view, valid, reference, valid, 100, gains));
  for (double g : gains) EXPECT_NEAR(g, 1.0 / 0.6, 0.03);
  // Too little overlap: no estimate.
  cv::Mat small(kRows, kCols, CV_8UC1, cv::Scalar(0));
  small(cv::Rect(0, 0, 5, 5)).setTo(255);
  EXPECT_FALSE(EstimateExposureGain(view, small, reference, valid, 100, gains));
}

// Brightness step at the provenance boundary, with and without compensation.
TEST(LabelStitcher, ExposureCompensationRemovesSeams) {
  const cv::Mat road = Texture(11);
  auto seam = [&](bool compensate) {
    StitchOptions options;
    options.exposure_compensation = compensate;
    options.min_overlap_cells = 50;
    LabelStitcher stitcher(kRows, kCols, options);
    // Frame 0 sees the near rows, frame 1 (exposed 1.5x brighter) the far ones,
    // overlapping in rows 15..24.
    stitcher.Add(MakeView(0, road, 1.f, cv::Rect(0, 15, kCols, 25)));
    stitcher.Add(MakeView(1, road * 1.5, 1.f, cv::Rect(0, 0, kCols, 25)));
    const StitchResult result = stitcher.Finish();
    // Error against the true road, per provenance.
    double error = 0.0;
    for (int r = 0; r < kRows; ++r)
      for (int c = 0; c < kCols; ++c) {
        const cv::Vec3b v = result.label.at<cv::Vec3b>(r, c);
        const cv::Vec3f t = road.at<cv::Vec3f>(r, c);
        for (int k = 0; k < 3; ++k) error += std::abs(v[k] - std::min(255.f, t[k]));
      }
    return std::make_pair(error / (kRows * kCols * 3), result.gains);
  };
  const auto [error_on, gains_on] = seam(true);
  const auto [error_off, gains_off] = seam(false);
  EXPECT_NEAR(gains_on[1], 1.0 / 1.5, 0.02);
  EXPECT_DOUBLE_EQ(gains_off[1], 1.0);
  EXPECT_LT(error_on, 1.5);
  EXPECT_GT(error_off, 20.0);
}

TEST(LabelStitcher, RejectsBadViews) {
  LabelStitcher stitcher(kRows, kCols, StitchOptions());
  const cv::Mat a(kRows, kCols, CV_32FC3, cv::Scalar::all(9));
  stitcher.Add(MakeView(2, a, 1.f, cv::Rect(0, 0, 3, 3)));
  EXPECT_THROW(stitcher.Add(MakeView(2, a, 1.f, cv::Rect(0, 0, 3, 3))), Error);  // not increasing
  BevView wrong = MakeView(3, a, 1.f, cv::Rect(0, 0, 3, 3));
  wrong.bgr = cv::Mat(5, 5, CV_32FC3);
  EXPECT_THROW(stitcher.Add(wrong), Error);
}

}  // namespace
}  // namespace bipm
