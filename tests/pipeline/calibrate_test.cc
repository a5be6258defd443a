// `bipm calibrate` on synthetic traversals (lib/synth) with exact ground
// truth: a start 0.15 m and 2 degrees off must come back to the true plane.
#include "pipeline/calibrate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bev/calibration.h"
#include "bev/homography.h"
#include "core/error.h"
#include "core/files.h"
#include "pipeline/pairs.h"
#include "pipeline/synth.h"
#include "robotcar/image.h"
#include "synth/ground_truth.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::kDeg;

// The initial calibration: the true plane perturbed as issue 6 asks.
Calibration InitialCalibration(const fs::path& traversal, const SynthOptions& synth) {
  const SynthGroundTruth gt = LoadSynthGroundTruth(traversal);
  Calibration calib;
  calib.camera_dir = "stereo/centre";
  calib.image_width = synth.camera.width;
  calib.image_height = synth.camera.height;
  calib.road_plane = gt.road_plane;
  calib.road_plane.height += 0.15;
  calib.road_plane.pitch += 2.0 * kDeg;
  calib.road_plane.roll += 2.0 * kDeg;
  calib.ego_mask.png = (traversal / "gt" / "bonnet_mask.png").string();
  calib.grid.x_min = 4.0;
  calib.grid.x_max = 20.0;
  calib.grid.y_min = -4.0;
  calib.grid.y_max = 4.0;
  calib.grid.resolution = 0.05;
  return calib;
}

class CalibrateSynth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    day_ = new testing::TempDir("bipm_calib_day");
    SynthOptions day = SynthPreset("test");
    RunSynth(day, day_->path());
    SaveCalibration(day_->path() / "initial.yaml", InitialCalibration(day_->path(), day),
                    "initial");

    dynamic_ = new testing::TempDir("bipm_calib_dynamic");
    SynthOptions dynamic = SynthPreset("test");
    dynamic.seed = 7;
    dynamic.objects.count = 8;
    dynamic.lighting.exposure_jitter = 0.08;
    RunSynth(dynamic, dynamic_->path());
    SaveCalibration(dynamic_->path() / "initial.yaml",
                    InitialCalibration(dynamic_->path(), dynamic), "initial");
  }
  static void TearDownTestSuite() {
    delete day_;
    delete dynamic_;
  }
  static CalibrateOptions Options(const fs::path& root, const fs::path& out) {
    CalibrateOptions options;
    options.traversal = root;
    options.calibration = root / "initial.yaml";
    options.output = out;
    options.frames = 8;
    options.threads = 2;
    return options;
  }
  static void ExpectTruth(const CalibrateResult& result, const fs::path& root) {
    const RoadPlane truth = LoadSynthGroundTruth(root).road_plane;
    const RoadPlane& got = result.refined.road_plane;
    EXPECT_NEAR(got.height, truth.height, 0.02);
    EXPECT_NEAR(got.pitch, truth.pitch, 0.2 * kDeg);
    EXPECT_NEAR(got.roll, truth.roll, 0.2 * kDeg);
    EXPECT_LT(result.alignment.final_cost, result.alignment.initial_cost);
    EXPECT_LT(result.alignment.final_rms, result.alignment.initial_rms);
    // Daytime road texture moves with the road: unmoved frames disagree far more.
    EXPECT_GT(result.alignment.static_rms, 2.0 * result.alignment.final_rms);
  }
  // The daytime calibration, run once and shared by the tests that inspect it.
  static const CalibrateResult& DayResult() {
    static const CalibrateResult result = [] {
      const fs::path out = day_->path() / "out" / "refined.yaml";
      CreateDirectories(out.parent_path());
      return Calibrate(Options(day_->path(), out));
    }();
    return result;
  }
  static testing::TempDir* day_;
  static testing::TempDir* dynamic_;
};
testing::TempDir* CalibrateSynth::day_ = nullptr;
testing::TempDir* CalibrateSynth::dynamic_ = nullptr;

TEST_F(CalibrateSynth, RecoversTruePlaneOnDaytimeTraversal) {
  const fs::path out = day_->path() / "out" / "refined.yaml";
  const CalibrateResult& result = DayResult();
  ExpectTruth(result, day_->path());
  EXPECT_GE(result.pairs.size(), 4u);
  // The file is the lib/bev format, round-trips, and names what produced it.
  const Calibration loaded = LoadCalibration(out);
  EXPECT_DOUBLE_EQ(loaded.road_plane.height, result.refined.road_plane.height);
  EXPECT_DOUBLE_EQ(loaded.road_plane.pitch, result.refined.road_plane.pitch);
  EXPECT_DOUBLE_EQ(loaded.road_plane.roll, result.refined.road_plane.roll);
  const std::string text = ReadFileToString(out);
  EXPECT_NE(text.find("# Refined by bipm calibrate"), std::string::npos);
  EXPECT_NE(text.find("std dev: height"), std::string::npos);
  EXPECT_NE(text.find(day_->path().filename().string()), std::string::npos);
  // The ego mask PNG path still resolves from the new directory.
  EXPECT_NO_THROW(BuildEgoMask(loaded));
  const std::string report = ReadFileToString(out.parent_path() / "refined.report.yaml");
  EXPECT_NE(report.find("cost:"), std::string::npos);
  EXPECT_NE(report.find("change:"), std::string::npos);
  EXPECT_TRUE(fs::exists(out.parent_path() / "refined.overlay.png"));
}

TEST_F(CalibrateSynth, RecoversTruePlaneWithMovingObjectsAndExposureJitter) {
  const fs::path out = dynamic_->path() / "refined.yaml";
  const CalibrateResult result = Calibrate(Options(dynamic_->path(), out));
  ExpectTruth(result, dynamic_->path());
}

TEST_F(CalibrateSynth, StationaryVehicleFailsAndWritesNothing) {
  // The test preset stands still from 40% to 55% of its 48 frames (3 s).
  const SynthGroundTruth gt = LoadSynthGroundTruth(day_->path());
  const fs::path out = day_->path() / "stationary.yaml";
  CalibrateOptions options = Options(day_->path(), out);
  options.start = gt.timestamps.front() + 1'250'000;
  options.end = gt.timestamps.front() + 1'600'000;
  try {
    Calibrate(options);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("stationary"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(day_->path() / "stationary.report.yaml"));
}

TEST(CalibrateNight, NightWithoutTextureFailsAndWritesNothing) {
  // Headlights only: the road texture drowns in sensor noise, and the plane
  // must not be "estimated" from it.
  testing::TempDir dir("bipm_calib_night");
  SynthOptions night = SynthPreset("night");
  night.camera.width = 320;
  night.camera.height = 240;
  night.drive.frames = 48;
  night.drive.chunk_frames = 20;
  night.drive.lane_change_seconds = 0.5;
  night.gt.orthophoto_resolution = 0.1;
  night.gt.orthophoto_margin = 10.0;
  RunSynth(night, dir.path());
  SaveCalibration(dir.path() / "initial.yaml", InitialCalibration(dir.path(), night), "initial");
  CalibrateOptions options;
  options.traversal = dir.path();
  options.calibration = dir.path() / "initial.yaml";
  options.output = dir.path() / "refined.yaml";
  options.frames = 8;
  options.threads = 2;
  try {
    Calibrate(options);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no file written"), std::string::npos) << e.what();
    // The reason, not only the symptom: the headlight pattern moves with the
    // camera, so the frames agree better unmoved than through any plane.
    EXPECT_NE(std::string(e.what()).find("moves with the camera"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(options.output));
  EXPECT_FALSE(fs::exists(options.ReportPath()));
  EXPECT_FALSE(fs::exists(options.OverlayPath()));
}

TEST_F(CalibrateSynth, TooFewFramesFails) {
  const SynthGroundTruth gt = LoadSynthGroundTruth(day_->path());
  CalibrateOptions options = Options(day_->path(), day_->path() / "few.yaml");
  options.start = gt.timestamps[0];
  options.end = gt.timestamps[0];
  EXPECT_THROW(Calibrate(options), Error);
  EXPECT_FALSE(fs::exists(day_->path() / "few.yaml"));
}

double Psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  diff = diff.mul(diff);
  const double mse = cv::mean(diff, mask)[0];
  return 10.0 * std::log10(1.0 / std::max(mse, 1e-12));
}

// Issue 6: labels made with the refined calibration are closer to the ground
// truth than with the initial one. Here the label is the frame's own IPM
// (lib/bev homography) compared with the true BEV (lib/synth), both grey,
// the IPM gain-matched to the ground truth over the valid cells.
TEST_F(CalibrateSynth, RefinedCalibrationGivesBevCloserToGroundTruth) {
  const CalibrateResult& result = DayResult();
  const SynthGroundTruth gt = LoadSynthGroundTruth(day_->path());
  const auto camera = LoadCameraModel(result.initial, day_->path(), "");
  const BevGrid& grid = result.initial.grid;
  const size_t frame = 5;
  const cv::Mat bgr = LoadBayerImage(
      day_->path() / "stereo" / "centre" / (std::to_string(gt.timestamps[frame]) + ".png"),
      BayerPattern::kGBRG);
  cv::Mat grey8, grey;
  cv::cvtColor(bgr, grey8, cv::COLOR_BGR2GRAY);
  grey8.convertTo(grey, CV_32F, 1.0 / 255.0);
  const cv::Mat undistorted = camera->Undistort(grey);
  cv::Mat truth8, truth;
  cv::cvtColor(RenderGroundTruthBev(gt, frame, gt.road_plane, grid), truth8, cv::COLOR_BGR2GRAY);
  truth8.convertTo(truth, CV_32F, 1.0 / 255.0);
  auto psnr_with = [&](const RoadPlane& plane) {
    const Eigen::Matrix3d H = ImageFromBev(*camera, Pose::Identity(), plane, grid);
    cv::Mat Hcv(3, 3, CV_64F);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) Hcv.at<double>(r, c) = H(r, c);
    }
    cv::Mat ipm, valid;
    cv::warpPerspective(undistorted, ipm, Hcv, truth.size(),
                        cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT,
                        cv::Scalar(-1));
    valid = ipm >= 0;
    const double gain = cv::mean(truth, valid)[0] / cv::mean(ipm, valid)[0];
    return Psnr(ipm * gain, truth, valid);
  };
  const double before = psnr_with(result.initial.road_plane);
  const double after = psnr_with(result.refined.road_plane);
  const double best = psnr_with(gt.road_plane);
  std::cout << "BEV PSNR vs ground truth: initial " << before << " dB, refined " << after
            << " dB, true plane " << best << " dB\n";
  EXPECT_GT(after, before + 1.0) << "before " << before << " after " << after << " truth " << best;
  EXPECT_NEAR(after, best, 0.5) << "before " << before << " after " << after;
}

// Issue 6, end to end: `bipm pairs` labels (stitched from future frames) built
// with the initial calibration, then regenerated in the same dataset with the
// refined one: every item is regenerated (the calibration hash changed) and
// the labels come measurably closer to the true BEV the dataset stores beside
// them (<split>_gt, rendered with the true road plane on the same grid).
double MeanLabelPsnr(const fs::path& dataset, int* labels) {
  double sum = 0.0;
  *labels = 0;
  for (const char* split : {"train", "test"}) {
    const fs::path b_dir = dataset / (std::string(split) + "_B");
    if (!fs::exists(b_dir)) continue;
    for (const auto& entry : fs::directory_iterator(b_dir)) {
      const std::string name = entry.path().filename().string();
      const cv::Mat label = cv::imread(entry.path().string(), cv::IMREAD_GRAYSCALE);
      const cv::Mat truth = cv::imread((dataset / (std::string(split) + "_gt") / name).string(),
                                       cv::IMREAD_GRAYSCALE);
      const cv::Mat mask = cv::imread((dataset / (std::string(split) + "_mask") / name).string(),
                                      cv::IMREAD_GRAYSCALE);
      EXPECT_FALSE(label.empty() || truth.empty() || mask.empty()) << name;
      if (label.empty() || truth.empty() || mask.empty()) continue;
      cv::Mat a, b;
      label.convertTo(a, CV_32F, 1.0 / 255.0);
      truth.convertTo(b, CV_32F, 1.0 / 255.0);
      // The label has the camera's exposure, the truth the orthophoto's.
      const double gain = cv::mean(b, mask)[0] / std::max(1e-6, cv::mean(a, mask)[0]);
      sum += Psnr(a * gain, b, mask);
      ++*labels;
    }
  }
  return *labels > 0 ? sum / *labels : 0.0;
}

TEST_F(CalibrateSynth, RegeneratedPairsLabelsAreCloserToGroundTruth) {
  const CalibrateResult& result = DayResult();
  ASSERT_TRUE(fs::exists(day_->path() / "out" / "refined.yaml"));
  PairsOptions pairs;
  pairs.traversals = {day_->path()};
  pairs.calibration = day_->path() / "initial.yaml";
  pairs.out = day_->path() / "pairs";
  pairs.stride = 6;
  pairs.min_coverage = 0.2;
  pairs.progress = false;
  const PairsSummary initial = RunPairs(pairs);
  ASSERT_GT(initial.written, 3);
  int labels_before = 0, labels_after = 0;
  const double before = MeanLabelPsnr(pairs.out, &labels_before);

  pairs.calibration = day_->path() / "out" / "refined.yaml";
  pairs.dry_run = true;
  const PairsSummary plan = RunPairs(pairs);
  EXPECT_EQ(plan.kept, 0);
  int inputs_changed = 0;
  for (const std::string& line : plan.plan)
    inputs_changed += line.find("(inputs changed)") != std::string::npos ? 1 : 0;
  EXPECT_EQ(inputs_changed, plan.items);
  pairs.dry_run = false;
  const PairsSummary refined = RunPairs(pairs);
  EXPECT_EQ(refined.kept, 0);
  EXPECT_EQ(refined.regenerated, refined.written);
  const double after = MeanLabelPsnr(pairs.out, &labels_after);
  std::cout << "stitched label PSNR vs ground truth over " << labels_after << " labels: initial "
            << before << " dB, refined " << after << " dB (plane height "
            << result.initial.road_plane.height << " -> " << result.refined.road_plane.height
            << ")\n";
  EXPECT_GE(labels_after, labels_before - 1);
  EXPECT_GT(after, before + 1.0) << "before " << before << " after " << after;
}

TEST_F(CalibrateSynth, CommandLine) {
  const std::string exe = testing::BipmExecutable();
  const fs::path out = day_->path() / "cli.yaml";
  std::string output;
  ASSERT_EQ(testing::RunCommand(exe + " --log-level warning calibrate " + day_->path().string() +
                                    " --calib " + (day_->path() / "initial.yaml").string() +
                                    " --out " + out.string() + " --frames 6 --threads 2",
                                &output),
            0)
      << output;
  EXPECT_NE(output.find("refined:"), std::string::npos) << output;
  EXPECT_TRUE(fs::exists(out));
  EXPECT_TRUE(fs::exists(day_->path() / "cli.report.yaml"));
  EXPECT_TRUE(fs::exists(day_->path() / "cli.overlay.png"));
  // Failure: a stationary stretch, exit status 1, a clear message, no file.
  const SynthGroundTruth gt = LoadSynthGroundTruth(day_->path());
  const fs::path bad = day_->path() / "cli_bad.yaml";
  EXPECT_EQ(
      testing::RunCommand(exe + " calibrate " + day_->path().string() + " --calib " +
                              (day_->path() / "initial.yaml").string() + " --out " + bad.string() +
                              " --start " + std::to_string(gt.timestamps.front() + 1'250'000) +
                              " --end " + std::to_string(gt.timestamps.front() + 1'600'000),
                          &output),
      1);
  EXPECT_NE(output.find("stationary"), std::string::npos) << output;
  EXPECT_FALSE(fs::exists(bad));
}

}  // namespace
}  // namespace bipm
