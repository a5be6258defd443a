// Pose refinement of a label's views (lib/bev/view_refine.h) on small
// synthetic traversals rendered in-process: planted pose errors recovered,
// a textureless road falls back, the bounds hold, thread count irrelevant.
#include "bev/view_refine.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "bev/calibration.h"
#include "bev/sampler.h"
#include "pipeline/synth.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::kDeg;
const fs::path kSource(BIPM_SOURCE_DIR);

// A rendered traversal with its frames decoded, and the calibration's mappers.
struct Scene {
  std::unique_ptr<testing::TempDir> dir;
  Calibration calib;
  std::unique_ptr<BevMapper> coarse;
  std::vector<cv::Mat> bgr;
  std::vector<RawPyramid> pyramids;
  std::vector<Pose> true_j_from_0;  // vehicle_j_from_vehicle_0 (exact VO)
};

Scene Render(bool textured, const std::string& vo_level = "exact") {
  Scene s;
  s.dir = std::make_unique<testing::TempDir>("bipm_view_refine");
  SynthOptions options = SynthPreset("test");
  options.drive.frames = 18;
  options.objects.count = 0;
  // Cruise: the drive's brake and stop squeezed into its last frames.
  options.drive.brake_start_fraction = 0.95;
  options.drive.brake_fraction = 0.02;
  options.drive.stop_fraction = 0.0;
  options.drive.accelerate_fraction = 0.02;
  if (!textured) {
    options.road.texture_contrast = 0.0;
    options.road.markings = false;
  }
  SetVoErrorLevel(vo_level, &options.vo);
  RunSynth(options, s.dir->path());
  s.calib = LoadCalibration(kSource / "calib/synth/test.yaml");
  if (!textured) {  // the ego lane only: kerbs and pavement are texture
    s.calib.grid.y_min = -1.0;
    s.calib.grid.y_max = 1.0;
  }
  const auto camera = LoadCameraModel(s.calib, s.dir->path(), "");
  PoseRefineOptions refine;
  refine.cell_factor = 1;  // the test grid's cells are 0.125 m already
  s.coarse = std::make_unique<BevMapper>(camera, s.calib.VehicleFromCamera(), s.calib.road_plane,
                                         RefineGrid(s.calib.grid, refine), BuildEgoMask(s.calib));
  const Traversal t = OpenTraversal(s.dir->path());
  const CameraStream& stream = t.RequireCamera("stereo/centre");
  for (size_t j = 0; j < stream.timestamps.size(); ++j) {
    s.bgr.push_back(LoadBayerImage(t.ImagePath(stream, stream.timestamps[j]), BayerPattern::kGBRG));
    const auto i_from_j = t.vo->trajectory.Relative(stream.timestamps[0], stream.timestamps[j]);
    EXPECT_TRUE(i_from_j.has_value());
    s.true_j_from_0.push_back(i_from_j->inverse());
  }
  for (const cv::Mat& image : s.bgr) s.pyramids.emplace_back(image, 7);
  return s;
}

PoseRefineOptions TestOptions() {
  PoseRefineOptions o;
  o.cell_factor = 1;
  // The test grid's cells are 0.125 m, 2.5 times the bench's: the default
  // blur of 1 cell would be 12.5 cm of road on 320x240 images.
  o.blur = 0.5;
  // Every view aligned: these tests measure the alignments; keyframes have
  // their own test.
  o.align_spacing = 0.0;
  return o;
}

// vehicle_j_from_vehicle_i from the VO poses.
Pose Relative(const Scene& s, int i, int j) {
  return s.true_j_from_0[j] * s.true_j_from_0[i].inverse();
}

// The road-plane motion D with estimate = reference * vehicle_from_road * D * road_from_vehicle.
Pose RoadMotion(const Scene& s, const Pose& reference, const Pose& estimate) {
  const Pose road_from_vehicle = s.calib.road_plane.RoadFromVehicle();
  return road_from_vehicle * reference.inverse() * estimate * road_from_vehicle.inverse();
}

double Yaw(const Pose& d) { return std::atan2(d.linear()(1, 0), d.linear()(0, 0)); }

// Label frame frames[0] (not frame 0: the first frame of a synth drive does
// not agree with the next ones to a few cm), its views at their VO poses.
std::vector<LabelCandidate> Candidates(const Scene& s, const std::vector<int>& frames) {
  std::vector<LabelCandidate> out;
  for (int j : frames) {
    LabelCandidate c;
    c.frame_offset = j - frames[0];
    c.time_offset = c.frame_offset / 16.0;
    c.vehicle_j_from_vehicle_i = Relative(s, frames[0], j);
    c.pyramid = &s.pyramids[j];
    out.push_back(c);
  }
  return out;
}

// Position (m) and yaw (rad) difference of frame j in frame i's road frame.
void PoseError(const Scene& s, const Pose& estimate, const Pose& truth, double* position,
               double* yaw) {
  const Pose road_from_vehicle = s.calib.road_plane.RoadFromVehicle();
  const Pose a = road_from_vehicle * estimate.inverse();
  const Pose b = road_from_vehicle * truth.inverse();
  *position = (a.translation() - b.translation()).head<2>().norm();
  *yaw = std::abs(Yaw(RoadMotion(s, truth, estimate)));
}

class ViewRefineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { scene_ = new Scene(Render(true)); }
  static void TearDownTestSuite() {
    delete scene_;
    scene_ = nullptr;
  }
  static Scene* scene_;
};
Scene* ViewRefineTest::scene_ = nullptr;

TEST_F(ViewRefineTest, PlantedPoseErrorIsRecovered) {
  const Scene& s = *scene_;
  std::vector<LabelCandidate> candidates = Candidates(s, {4, 6, 8, 10, 12});
  // A VO-like error on one view: 8 cm along, 5 cm across, 0.3 deg.
  const int planted = 3;
  candidates[planted].vehicle_j_from_vehicle_i = ApplyRoadCorrection(
      candidates[planted].vehicle_j_from_vehicle_i, s.calib.road_plane, 0.3 * kDeg, 0.08, -0.05);
  double position = 0, yaw = 0;
  PoseError(s, candidates[planted].vehicle_j_from_vehicle_i, Relative(s, 4, 10), &position, &yaw);
  ASSERT_GT(position, 0.05);  // the planted error is real
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, TestOptions());
  ASSERT_EQ(stats.views.size(), 4u);
  for (const ViewCorrection& v : stats.views) EXPECT_TRUE(v.refined) << v.fallback;
  // A planted error is significant: the window does not keep VO.
  EXPECT_FALSE(stats.kept_vo);
  EXPECT_GT(stats.significance, TestOptions().vo_gate);
  // The planted view to 1 cm / 0.05 deg; the others (exact VO) stay within
  // 2 cm: the views disagree with their true poses by that much (see
  // docs/pairs.md, pose refinement).
  for (size_t k = 1; k < candidates.size(); ++k) {
    PoseError(s, candidates[k].vehicle_j_from_vehicle_i,
              Relative(s, 4, 4 + candidates[k].frame_offset), &position, &yaw);
    EXPECT_LT(position, static_cast<int>(k) == planted ? 0.01 : 0.02) << "view " << k;
    EXPECT_LT(yaw, 0.05 * kDeg) << "view " << k;
  }
}

// Exact VO: every view of the clip (frames 5-17 against label frame 4).
// What is left is the floor of the photometric comparison on 320x240 images
// and 0.125 m cells (docs/pairs.md, pose refinement). Measured over the 8
// refined views: mean 1.94 cm, max 2.84 cm, max yaw 0.026 deg with matched
// footprints (2.01 / 2.97 cm / 0.026 deg without).
// The VO gate off: the alignments' own floor, not the gate, is measured.
TEST_F(ViewRefineTest, ExactViewsStayPut) {
  const Scene& s = *scene_;
  std::vector<int> frames;
  for (int j = 4; j < static_cast<int>(s.pyramids.size()); ++j) frames.push_back(j);
  std::vector<LabelCandidate> candidates = Candidates(s, frames);
  PoseRefineOptions options = TestOptions();
  options.vo_gate = 0.0;
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, options);
  EXPECT_FALSE(stats.kept_vo);
  ASSERT_EQ(stats.views.size(), frames.size() - 1);
  double sum = 0, worst = 0, worst_yaw = 0;
  int refined = 0;
  for (size_t k = 1; k < candidates.size(); ++k) {
    if (!stats.views[k - 1].refined) continue;
    double position = 0, yaw = 0;
    PoseError(s, candidates[k].vehicle_j_from_vehicle_i,
              Relative(s, frames[0], frames[0] + candidates[k].frame_offset), &position, &yaw);
    ++refined;
    sum += position;
    worst = std::max(worst, position);
    worst_yaw = std::max(worst_yaw, yaw);
  }
  ASSERT_GE(refined, 6);  // the views of the first 5 m; farther ones lack overlap
  const double mean = sum / refined;
  std::printf("exact views: %d of %zu refined, move mean %.4f m, max %.4f m, max yaw %.4f deg\n",
              refined, candidates.size() - 1, mean, worst, worst_yaw / kDeg);
  EXPECT_LT(mean, 0.022);
  EXPECT_LT(worst, 0.032);
  EXPECT_LT(worst_yaw, 0.05 * kDeg);
}

// The same window with the VO gate: its corrections are that floor, none
// significant, so every view keeps its VO pose exactly.
TEST_F(ViewRefineTest, ExactVoWindowKeepsVo) {
  const Scene& s = *scene_;
  std::vector<int> frames;
  for (int j = 4; j < static_cast<int>(s.pyramids.size()); ++j) frames.push_back(j);
  std::vector<LabelCandidate> candidates = Candidates(s, frames);
  const std::vector<LabelCandidate> vo = candidates;
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, TestOptions());
  std::printf("exact views: significance %.1f (gate %.0f)\n", stats.significance,
              TestOptions().vo_gate);
  EXPECT_GE(stats.refined, 6);  // aligned, then judged
  EXPECT_GT(stats.significance, 0.0);
  EXPECT_LE(stats.significance, TestOptions().vo_gate);
  EXPECT_TRUE(stats.kept_vo);
  EXPECT_EQ(stats.max_shift, 0.0);
  for (size_t k = 0; k < candidates.size(); ++k) {
    EXPECT_TRUE(candidates[k].vehicle_j_from_vehicle_i.matrix() ==
                vo[k].vehicle_j_from_vehicle_i.matrix())
        << "view " << k;
    if (!stats.views.empty() && k > 0 && stats.views[k - 1].dropped) continue;
    EXPECT_EQ(candidates[k].pyramid, vo[k].pyramid) << "view " << k;
  }
}

// The view is left out of the label (its pyramid nulled) unless
// drop_on_bound is off; either way its pose is VO's, never moved further.
TEST_F(ViewRefineTest, ErrorBeyondTheBoundKeepsVoAndNeverMovesFurther) {
  const Scene& s = *scene_;
  for (const bool drop : {true, false}) {
    std::vector<LabelCandidate> candidates = Candidates(s, {4, 6, 8});
    // 0.6 m: far beyond the 0.15 m + 2 % bound of a view 2-3 m on.
    const Pose vo = ApplyRoadCorrection(candidates[2].vehicle_j_from_vehicle_i, s.calib.road_plane,
                                        0.0, 0.6, 0.0);
    candidates[2].vehicle_j_from_vehicle_i = vo;
    PoseRefineOptions options = TestOptions();
    options.drop_on_bound = drop;
    const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, options);
    ASSERT_EQ(stats.views.size(), 2u);
    EXPECT_FALSE(stats.views[1].refined);
    EXPECT_EQ(stats.views[1].fallback, "on the bound");
    EXPECT_EQ(stats.fallbacks, 1);
    EXPECT_TRUE(candidates[2].vehicle_j_from_vehicle_i.isApprox(vo, 1e-12));
    EXPECT_EQ(stats.views[1].dropped, drop);
    EXPECT_EQ(stats.dropped, drop ? 1 : 0);
    EXPECT_EQ(candidates[2].pyramid == nullptr, drop);
    EXPECT_NE(candidates[1].pyramid, nullptr);  // the refined view stays
    // The other view is exact: no correction significant, yet the view
    // beyond its bound stays out (a glitch among exact steps).
    EXPECT_TRUE(stats.kept_vo);
  }
}

// bound_patience: a solve that sits on its bound stops early; the view is
// judged on the bound all the same, and the others are untouched.
TEST_F(ViewRefineTest, ASolveOnItsBoundStopsEarlyWithTheSameVerdict) {
  const Scene& s = *scene_;
  std::vector<PoseRefineStats> runs;
  std::vector<std::vector<LabelCandidate>> placed;
  for (const int patience : {0, 3}) {
    std::vector<LabelCandidate> candidates = Candidates(s, {4, 6, 8, 10});
    for (size_t k : {2, 3}) {  // a glitch before view 2: VO off by 0.4 m from there on
      candidates[k].vehicle_j_from_vehicle_i = ApplyRoadCorrection(
          candidates[k].vehicle_j_from_vehicle_i, s.calib.road_plane, 0.0, 0.0, 0.4);
    }
    PoseRefineOptions options = TestOptions();
    options.bound_patience = patience;
    runs.push_back(RefineViewPoses(*s.coarse, &candidates, options));
    placed.push_back(candidates);
  }
  ASSERT_EQ(runs[0].views.size(), 3u);
  ASSERT_EQ(runs[1].views.size(), 3u);
  EXPECT_TRUE(runs[0].views[0].refined);
  for (size_t v = 0; v < 3; ++v) {
    const ViewCorrection &before = runs[0].views[v], &after = runs[1].views[v];
    std::printf("view %zu: %s, %d iterations without patience, %d with\n", v + 1,
                before.refined ? "refined" : before.fallback.c_str(), before.iterations,
                after.iterations);
    EXPECT_EQ(after.refined, before.refined) << "view " << v + 1;
    EXPECT_EQ(after.fallback, before.fallback) << "view " << v + 1;
    EXPECT_TRUE(placed[1][v + 1].vehicle_j_from_vehicle_i.isApprox(
        placed[0][v + 1].vehicle_j_from_vehicle_i, 1e-9))
        << "view " << v + 1;
    if (before.fallback == "on the bound") {
      EXPECT_LT(after.iterations, before.iterations) << "view " << v + 1;
    } else {
      EXPECT_EQ(after.iterations, before.iterations) << "view " << v + 1;
    }
  }
  EXPECT_EQ(runs[0].views[1].fallback, "on the bound");
  EXPECT_EQ(runs[0].views[2].fallback, "on the bound");
}

// Keyframes: with a smooth VO drift (1.5 % scale, a yaw walk) on the whole
// window, only views ~0.8 m apart are aligned; the chain places each view
// between as close to the truth as the aligned ones on either side, a third
// of VO's error or less.
TEST_F(ViewRefineTest, KeyframesPlaceTheViewsBetween) {
  const Scene& s = *scene_;
  std::vector<int> frames;
  for (int j = 4; j < static_cast<int>(s.pyramids.size()); ++j) frames.push_back(j);
  std::vector<LabelCandidate> candidates = Candidates(s, frames);
  const auto drift = [&](const Pose& pose, size_t k) {
    return ApplyRoadCorrection(pose, s.calib.road_plane, 0.02 * kDeg * static_cast<double>(k),
                               0.015 * pose.translation().norm(), 0.0);
  };
  for (size_t k = 1; k < candidates.size(); ++k) {
    candidates[k].vehicle_j_from_vehicle_i = drift(candidates[k].vehicle_j_from_vehicle_i, k);
  }
  PoseRefineOptions options = TestOptions();
  options.align_spacing = 0.8;
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, options);
  ASSERT_EQ(stats.views.size(), frames.size() - 1);
  EXPECT_GE(stats.followed, 4);
  EXPECT_GE(stats.refined, 4);
  EXPECT_FALSE(stats.kept_vo);
  // Per view: position and yaw off the truth, after refinement and on VO.
  std::vector<double> position(candidates.size()), yaw(candidates.size());
  std::vector<double> vo_position(candidates.size()), vo_yaw(candidates.size());
  for (size_t k = 1; k < candidates.size(); ++k) {
    const Pose truth = Relative(s, frames[0], frames[0] + candidates[k].frame_offset);
    PoseError(s, candidates[k].vehicle_j_from_vehicle_i, truth, &position[k], &yaw[k]);
    PoseError(s, drift(truth, k), truth, &vo_position[k], &vo_yaw[k]);
    const ViewCorrection& v = stats.views[k - 1];
    EXPECT_FALSE(v.refined && v.followed) << "view " << k;
    std::printf("%s view %zu: VO off %.4f m %.4f deg, placed %.4f m, %.4f deg off\n",
                v.followed ? "followed" : "aligned", k, vo_position[k], vo_yaw[k] / kDeg,
                position[k], yaw[k] / kDeg);
  }
  int checked = 0;
  for (size_t k = 2; k + 1 < candidates.size(); ++k) {
    if (!stats.views[k - 1].followed || !stats.views[k - 2].refined || !stats.views[k].refined) {
      continue;
    }
    ++checked;
    EXPECT_LE(position[k], std::max(position[k - 1], position[k + 1]) + 0.003) << "view " << k;
    EXPECT_LE(yaw[k], std::max(yaw[k - 1], yaw[k + 1]) + 0.01 * kDeg) << "view " << k;
    EXPECT_LT(position[k], vo_position[k] / 3) << "view " << k;
    EXPECT_LT(yaw[k], vo_yaw[k] / 3) << "view " << k;
  }
  EXPECT_GE(checked, 3);
}

// A VO jump between keyframes: the keyframe after it restarts the chain and
// the views it skipped are aligned after all, the one at the jump included.
TEST_F(ViewRefineTest, AJumpBetweenKeyframesHasTheViewsBeforeItAligned) {
  const Scene& s = *scene_;
  std::vector<int> frames;
  for (int j = 4; j < static_cast<int>(s.pyramids.size()); ++j) frames.push_back(j);
  PoseRefineOptions options = TestOptions();
  options.align_spacing = 0.8;
  // Where keyframes fall on exact VO: the jump goes onto a followed view.
  size_t jump = 0;
  {
    std::vector<LabelCandidate> candidates = Candidates(s, frames);
    const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, options);
    for (size_t k = 3; k < stats.views.size() && jump == 0; ++k) {
      if (stats.views[k].followed) jump = k + 1;
    }
  }
  ASSERT_GT(jump, 0u);
  std::vector<LabelCandidate> candidates = Candidates(s, frames);
  for (size_t k = jump; k < candidates.size(); ++k) {  // every view from the jump on
    candidates[k].vehicle_j_from_vehicle_i = ApplyRoadCorrection(
        candidates[k].vehicle_j_from_vehicle_i, s.calib.road_plane, 0.2 * kDeg, 0.08, 0.04);
  }
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, options);
  ASSERT_EQ(stats.views.size(), frames.size() - 1);
  EXPECT_FALSE(stats.views[jump - 1].followed);
  EXPECT_TRUE(stats.views[jump - 1].refined) << stats.views[jump - 1].fallback;
  double position = 0, yaw = 0;
  PoseError(s, candidates[jump].vehicle_j_from_vehicle_i,
            Relative(s, frames[0], frames[0] + candidates[jump].frame_offset), &position, &yaw);
  EXPECT_LT(position, 0.02);
  EXPECT_LT(yaw, 0.05 * kDeg);
}

TEST_F(ViewRefineTest, SameResultWhateverTheThreadCount) {
  const Scene& s = *scene_;
  std::vector<Pose> results[2];
  for (int threads : {1, 2}) {
    tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
    std::vector<LabelCandidate> candidates = Candidates(s, {4, 7, 10, 13});
    candidates[2].vehicle_j_from_vehicle_i = ApplyRoadCorrection(
        candidates[2].vehicle_j_from_vehicle_i, s.calib.road_plane, -0.2 * kDeg, 0.05, 0.03);
    RefineViewPoses(*s.coarse, &candidates, TestOptions());
    for (const auto& c : candidates) results[threads - 1].push_back(c.vehicle_j_from_vehicle_i);
  }
  ASSERT_EQ(results[0].size(), results[1].size());
  for (size_t k = 0; k < results[0].size(); ++k)
    EXPECT_TRUE(results[0][k].matrix() == results[1][k].matrix()) << "view " << k;
}

TEST(ViewRefineChainTest, StrongVoChainStaysWithinItsBounds) {
  const Scene s = Render(true, "strong");
  std::vector<int> frames;
  for (int j = 4; j < static_cast<int>(s.pyramids.size()); ++j) frames.push_back(j);
  std::vector<LabelCandidate> candidates = Candidates(s, frames);
  const std::vector<LabelCandidate> vo = candidates;
  PoseRefineOptions options = TestOptions();
  options.vo_gate = 0.0;  // the corrections themselves, however small
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, options);
  ASSERT_EQ(stats.views.size(), frames.size() - 1);
  EXPECT_GT(stats.refined, 0);
  for (size_t k = 1; k < candidates.size(); ++k) {
    const ViewCorrection& v = stats.views[k - 1];
    EXPECT_LE(v.shift, std::sqrt(2.0) * v.max_shift) << "view " << k;
    EXPECT_LE(std::abs(v.yaw), v.max_yaw) << "view " << k;
    // The pose moved by exactly the correction reported, a motion in the
    // road plane (and not at all beyond its bound; a view that kept VO
    // follows the chain's steps).
    const Pose d =
        RoadMotion(s, vo[k].vehicle_j_from_vehicle_i, candidates[k].vehicle_j_from_vehicle_i);
    EXPECT_NEAR(Yaw(d), v.yaw, 1e-9) << "view " << k;
    EXPECT_NEAR(d.translation().z(), 0.0, 1e-9) << "view " << k;
    if (!v.refined && v.fallback == "on the bound") {
      EXPECT_TRUE(d.isApprox(Pose::Identity(), 1e-12)) << "view " << k;
    }
  }
}

TEST(ViewRefineTexturelessTest, BareRoadFallsBackAndIsFlagged) {
  const Scene s = Render(false);
  std::vector<LabelCandidate> candidates = Candidates(s, {4, 6, 8, 10});
  const std::vector<LabelCandidate> vo = candidates;
  const PoseRefineStats stats = RefineViewPoses(*s.coarse, &candidates, TestOptions());
  ASSERT_EQ(stats.views.size(), 3u);
  EXPECT_EQ(stats.fallbacks, 3);
  EXPECT_EQ(stats.refined, 0);
  for (size_t k = 1; k < candidates.size(); ++k) {
    EXPECT_EQ(stats.views[k - 1].fallback, "textureless") << stats.views[k - 1].cells;
    EXPECT_TRUE(candidates[k].vehicle_j_from_vehicle_i.matrix() ==
                vo[k].vehicle_j_from_vehicle_i.matrix());
  }
}

}  // namespace
}  // namespace bipm
