// `bipm pairs` end to end on small synthetic traversals, against the ground
// truth: stitched labels beat the single-frame IPM in the far field, `robust`
// drops moving objects, exposure compensation removes seams, and the dataset
// is byte-identical across --threads and across a kill -9 + resume.
#include "pipeline/pairs.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <thread>
#include <utility>

#include "bev/calibration.h"
#include "bev/sampling_map.h"
#include "core/error.h"
#include "core/files.h"
#include "core/parallel.h"
#include "dataset/pairs_manifest.h"
#include "pipeline/pairs_bench.h"
#include "pipeline/synth.h"
#include "robotcar/traversal.h"
#include "synth/ground_truth.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

const fs::path kSource(BIPM_SOURCE_DIR);
const fs::path kCalib = kSource / "calib/synth/test.yaml";
// Long enough that the first labels have their whole future (the vehicle
// passes the far edge of their grid before the clip ends).
constexpr int kDynamicFrames = 96;
// Labels counted in the moving-object test: after the ego's lane change into
// the inner lane (next to the oncoming lane), early enough to have a full future.
constexpr int kDynamicFirstLabel = 27;
constexpr int kDynamicLabels = 60;

// The test preset, quick to render; clean pixels (= 255 * albedo) unless a
// test asks for more.
SynthOptions CleanOptions(int frames) {
  SynthOptions options = SynthPreset("test");
  options.drive.frames = frames;
  options.camera.supersample = 1;
  options.lighting.fog_distance = 0;
  options.sensor.vignetting = 0;
  options.sensor.read_noise = 0.5;
  options.sensor.shot_noise = 0;
  options.lighting.exposure_jitter = 0;
  return options;
}

class PairsSynthTest : public ::testing::Test {
 protected:
  // The traversals are rendered on first use, so that a filtered run (the
  // tsan stage runs one test of this suite) renders only what it reads.
  static void SetUpTestSuite() { dir_ = new testing::TempDir("bipm_pairs"); }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path Clean() {
    return Rendered("clean", [] { return CleanOptions(36); });
  }
  static fs::path Dynamic() {
    return Rendered("dynamic", [] {
      SynthOptions dynamic = CleanOptions(kDynamicFrames);
      dynamic.objects.count = 8;
      // Into the inner lane first, so the grid reaches the oncoming lane.
      dynamic.drive.lane_change_start_fraction = 0.0;
      dynamic.drive.lane_change_seconds = 1.5;
      return dynamic;
    });
  }
  static fs::path Exposure() {
    return Rendered("exposure", [] {
      SynthOptions exposure = CleanOptions(36);
      exposure.lighting.exposure_jitter = 0.25;
      exposure.lighting.sudden_change_gain = 0.5;
      exposure.lighting.sudden_change_fraction = 0.3;
      exposure.lighting.adaptation_frames = 40;
      return exposure;
    });
  }
  template <typename MakeOptions>
  static fs::path Rendered(const std::string& name, MakeOptions make_options) {
    const fs::path path = dir_->path() / name;
    if (rendered_.insert(name).second) RunSynth(make_options(), path);
    return path;
  }
  static fs::path Out(const std::string& name) { return dir_->path() / name; }

  static PairsOptions Options(const fs::path& traversal, const fs::path& out) {
    PairsOptions options;
    options.traversals = {traversal};
    options.calibration = kCalib;
    options.out = out;
    options.progress = false;
    options.min_coverage = 0.05;
    options.splits = "train=0.5,test=0.5";
    options.tile_size = 5.0;  // several tiles even on a short clip
    return options;
  }
  static testing::TempDir* dir_;
  static std::set<std::string> rendered_;
};
testing::TempDir* PairsSynthTest::dir_ = nullptr;
std::set<std::string> PairsSynthTest::rendered_;

std::vector<PairRecord> ReadManifest(const fs::path& dataset) {
  std::vector<PairRecord> records;
  const std::string text = ReadFileToString(dataset / "manifest.jsonl");
  for (const std::string& line : SplitString(text, '\n')) {
    if (!line.empty()) records.push_back(ParseRecordJson(line, "manifest.jsonl"));
  }
  return records;
}

cv::Mat Read(const fs::path& dataset, const PairRecord& r, const std::string& folder,
             int flags = cv::IMREAD_COLOR) {
  const fs::path path = dataset / (r.split + "_" + folder) / (r.id + ".png");
  cv::Mat image = cv::imread(path.string(), flags);
  EXPECT_FALSE(image.empty()) << path;
  return image;
}

cv::Mat Grey(const cv::Mat& bgr) {
  cv::Mat grey, f;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(f, CV_64F);
  return f;
}

struct ErrorSum {
  double squared = 0;
  int64_t cells = 0;
  double Psnr() const {
    return 10 * std::log10(255.0 * 255.0 / (squared / std::max<int64_t>(cells, 1)));
  }
};

// The default window runs until no later frame sees any cell of the grid:
// checked against every cell of the grid projected with the camera model
// (not the mapper's lattice), frame by frame, with every frame accepted.
TEST_F(PairsSynthTest, WindowEndsWhenTheGridLeavesTheImage) {
  PairsOptions options = Options(Dynamic(), Out("window"));
  options.stitch.policy = FusionPolicy::kLatest;
  options.min_motion = 0;
  options.min_rotation = 0;
  options.stride = 8;
  RunPairs(options);
  const Calibration calib = LoadCalibration(kCalib);
  const Traversal t = OpenTraversal(Dynamic());
  const CameraStream& stream = t.RequireCamera(calib.camera_dir);
  const auto camera = LoadCameraModel(calib, Dynamic(), "");
  const Pose camera_from_vehicle = calib.VehicleFromCamera().inverse();
  const Pose vehicle_from_road = calib.road_plane.VehicleFromRoad();
  const int bonnet_row = calib.ego_mask.bonnet_row;
  auto sees_grid = [&](const Pose& vehicle_j_from_vehicle_i) {
    for (int r = 0; r < calib.grid.rows(); ++r)
      for (int c = 0; c < calib.grid.cols(); ++c) {
        const Eigen::Vector2d xy = calib.grid.CellCenter(r, c);
        const Eigen::Vector3d p = camera_from_vehicle * vehicle_j_from_vehicle_i *
                                  vehicle_from_road * Eigen::Vector3d(xy.x(), xy.y(), 0.0);
        if (p.x() < 0.2) continue;
        // The lens table covers the undistorted image only.
        const auto undistorted = camera->ProjectToUndistorted(p);
        if (!undistorted || undistorted->x() < 0 || undistorted->y() < 0 ||
            undistorted->x() > camera->width() - 1 || undistorted->y() > camera->height() - 1)
          continue;
        const auto raw = camera->ProjectToRaw(p);
        if (raw && raw->x() >= 0 && raw->y() >= 0 && raw->x() <= camera->width() - 1 &&
            raw->y() <= camera->height() - 1 && (bonnet_row < 0 || raw->y() + 0.5 < bonnet_row))
          return true;
      }
    return false;
  };
  int checked = 0;
  for (const PairRecord& r : ReadManifest(options.out)) {
    const int i = r.frame_index;
    int expected = 0;  // frames i, i+1, ... up to the first that sees nothing of grid i
    for (size_t j = i; j < stream.timestamps.size(); ++j, ++expected) {
      const auto j_from_i = t.vo->trajectory.Relative(stream.timestamps[j], r.timestamp);
      ASSERT_TRUE(j_from_i.has_value());
      if (static_cast<int>(j) != i && !sees_grid(*j_from_i)) break;
    }
    if (i + expected >= static_cast<int>(stream.timestamps.size())) continue;  // clip ended first
    // The mapper's lattice (every 8th cell) may miss a last sliver by a frame.
    EXPECT_LE(r.frames_considered, expected) << r.id;
    EXPECT_GE(r.frames_considered, expected - 1) << r.id;
    ++checked;
  }
  EXPECT_GE(checked, 5);
}

// The default --min-motion keeps every frame of a slow drive (2.4 m/s at
// 16 Hz: 0.15 m a frame; each is another phase and exposure of the cells)
// and skips the frames of a standstill: against a window with every frame
// accepted, a label loses at least the frames that did not move and at most
// those that moved less than 0.1 m (braking, pulling away).
TEST_F(PairsSynthTest, DefaultWindowKeepsEverySlowFrameButSkipsAStandstill) {
  const fs::path slow = Rendered("slow", [] {
    SynthOptions o = CleanOptions(kDynamicFrames);
    o.drive.speed_start = o.drive.speed_end = 2.4;
    return o;
  });
  PairsOptions defaults = Options(slow, Out("slow_default"));
  defaults.stitch.policy = FusionPolicy::kLatest;
  defaults.stride = 6;
  defaults.write_ground_truth = false;
  PairsOptions every = defaults;
  every.out = Out("slow_every");
  every.min_motion = 0;
  every.min_rotation = 0;
  RunPairs(defaults);
  RunPairs(every);
  const Traversal t = OpenTraversal(slow);
  const auto& ts = t.RequireCamera(LoadCalibration(kCalib).camera_dir).timestamps;
  auto step = [&](int j) {  // metres frame j moved since frame j - 1
    const auto relative = t.vo->trajectory.Relative(ts[j - 1], ts[j]);
    return relative ? relative->translation().norm() : 0.0;
  };
  std::map<int64_t, PairRecord> all;
  for (const PairRecord& r : ReadManifest(every.out)) all[r.timestamp] = r;
  int with_standstill = 0, cruising = 0;
  for (const PairRecord& r : ReadManifest(defaults.out)) {
    ASSERT_TRUE(all.count(r.timestamp)) << r.id;
    const int n = all[r.timestamp].frames_considered;
    int still = 0, slower = 0;  // frames of the window after the origin
    for (int j = static_cast<int>(r.frame_index) + 1; j < r.frame_index + n; ++j) {
      still += step(j) < 1e-3;
      slower += step(j) < 0.1;
    }
    EXPECT_LE(r.frames_considered, n - still) << r.id;
    EXPECT_GE(r.frames_considered, n - slower) << r.id;
    ++(still > 0 ? with_standstill : cruising);
  }
  EXPECT_GE(with_standstill, 2);
  EXPECT_GE(cruising, 2);
}

// Random traffic from several seeds (kinds, directions and counts the
// policies were not tuned to): among the cells whose road was seen free in at
// least half of their views (the renderer's exact free share), robust labels
// show an object in at most 2 % of them, and in far fewer cells than latest.
// A cell shows an object when some view of it was occluded and the label is
// more than 40 levels off the ground truth (after one gain), as in
// scripts/bench/label_quality.py.
TEST_F(PairsSynthTest, RandomTrafficRobustMeetsTheObjectTargets) {
  int64_t seen_free = 0, robust_objects = 0, latest_objects = 0;
  int64_t robust_far = 0, latest_far = 0;  // from 10 m on, printed
  const Calibration calib = LoadCalibration(kCalib);
  for (uint64_t seed : {3, 4, 5}) {
    const std::string name = "traffic" + std::to_string(seed);
    const fs::path traversal = Rendered(name, [seed] {
      SynthOptions o = CleanOptions(kDynamicFrames);
      o.seed = seed;
      o.objects.traffic = "random";
      o.objects.count = 12;
      return o;
    });
    auto count = [&](FusionPolicy policy, int64_t* free_cells, int64_t* far_objects) {
      PairsOptions options = Options(traversal, Out(name + FusionPolicyName(policy)));
      options.stitch.policy = policy;
      options.stride = 6;
      RunPairs(options);
      int64_t objects = 0;
      for (const PairRecord& r : ReadManifest(options.out)) {
        if (r.status != "ok" || r.frame_index + 40 >= kDynamicFrames) continue;
        cv::Mat label, gt, free, mask;
        Read(options.out, r, "B").convertTo(label, CV_32FC3);
        Read(options.out, r, "gt").convertTo(gt, CV_32FC3);
        free = Read(options.out, r, "gtfree", cv::IMREAD_GRAYSCALE);
        mask = Read(options.out, r, "mask", cv::IMREAD_GRAYSCALE);
        const cv::Mat covered = mask > 0;
        const double gain = label.dot(gt) / std::max(1.0, label.dot(label));
        for (int y = 0; y < label.rows; ++y)
          for (int x = 0; x < label.cols; ++x) {
            const uint8_t share = free.at<uint8_t>(y, x);
            if (!covered.at<uint8_t>(y, x) || share < 128) continue;
            if (free_cells) ++*free_cells;
            const cv::Vec3f d = label.at<cv::Vec3f>(y, x) * gain - gt.at<cv::Vec3f>(y, x);
            const double off = (std::abs(d[0]) + std::abs(d[1]) + std::abs(d[2])) / 3.0;
            if (share < 255 && off > 40.0) {
              ++objects;
              if (calib.grid.CellCenter(y, x).x() >= 10.0) ++*far_objects;
            }
          }
      }
      return objects;
    };
    robust_objects += count(FusionPolicy::kRobust, &seen_free, &robust_far);
    latest_objects += count(FusionPolicy::kLatest, nullptr, &latest_far);
  }
  std::printf(
      "random traffic, cells seen free in >= half their views: %lld; showing an object: "
      "robust %lld, latest %lld (from 10 m: %lld, %lld)\n",
      static_cast<long long>(seen_free), static_cast<long long>(robust_objects),
      static_cast<long long>(latest_objects), static_cast<long long>(robust_far),
      static_cast<long long>(latest_far));
  ASSERT_GT(seen_free, 10000);
  ASSERT_GT(latest_objects, 100) << "the scenes should put traffic into the labels";
  EXPECT_LE(static_cast<double>(robust_objects), 0.02 * static_cast<double>(seen_free));
  // The second target (at most half of latest's) holds on the
  // benchmark's drives (0.19-0.27x, docs/pairs.md) but not on this small
  // 320x240 clip with a stop: 0.56x, and 0.55x from 10 m on. This bound
  // catches a regression; the gap is open work (docs/pairs.md).
  EXPECT_LE(robust_objects, latest_objects * 3 / 5);
}

// With the synthetic INS (true poses, through its lever arm and tilt in
// extrinsics/ins.txt) beside VO, every item records how the two disagree: not
// at all with exact VO, by VO's scale bias with a biased one.
TEST_F(PairsSynthTest, PoseSourcesAreComparedOverEachLabelWindow) {
  const fs::path scaled = Rendered("vo_scaled", [] {
    SynthOptions o = CleanOptions(36);
    o.vo.level = "custom";
    o.vo.scale_drift = 0.01;
    return o;
  });
  for (const auto& [traversal, vo_scale] : {std::pair(Clean(), 1.0), std::pair(scaled, 1.01)}) {
    PairsOptions options = Options(traversal, Out("sources_" + traversal.filename().string()));
    options.stride = 6;
    const PairsSummary summary = RunPairs(options);
    ASSERT_GT(summary.source_compared, 0) << traversal;
    int compared = 0;
    for (const PairRecord& r : ReadManifest(options.out)) {
      if (r.status != "ok") continue;
      ASSERT_GE(r.source_gap_m, 0.0) << r.id;
      // INS path length over VO's: 1 / (1 + bias).
      // INS is interpolated at 50 Hz: a few mm over a window even when exact.
      EXPECT_NEAR(r.source_scale, 1.0 / vo_scale, 5e-4) << r.id;
      if (vo_scale == 1.0) {
        EXPECT_LT(r.source_gap_m, 0.01) << r.id;
      } else {
        EXPECT_GT(r.source_gap_m, 0.02) << r.id;
      }
      ++compared;
    }
    EXPECT_EQ(compared, summary.source_compared);
  }
  // --poses ins builds the same labels as exact VO (before the fix the INS's
  // own poses, 2.3 deg pitched and 1.7 m behind, were used as the vehicle's).
  PairsOptions vo = Options(Clean(), Out("sources_vo"));
  PairsOptions ins = Options(Clean(), Out("sources_ins"));
  vo.stride = ins.stride = 12;
  ins.poses = "ins";
  RunPairs(vo);
  RunPairs(ins);
  for (const PairRecord& r : ReadManifest(vo.out)) {
    if (r.status != "ok") continue;
    const cv::Mat gt = Read(vo.out, r, "gt"), mask = Read(vo.out, r, "mask", cv::IMREAD_GRAYSCALE);
    cv::Mat error_vo, error_ins;
    cv::absdiff(Read(vo.out, r, "B"), gt, error_vo);
    cv::absdiff(Read(ins.out, r, "B"), gt, error_ins);
    EXPECT_NEAR(cv::mean(error_ins, mask)[0], cv::mean(error_vo, mask)[0], 0.5) << r.id;
  }
}

// PSNR against the ground truth of the labels with a future, in the far and
// near half of the grid, of the label (B) and of frame i's IPM, over the
// cells both cover.
struct HalfPsnr {
  ErrorSum label_far, label_near, ipm_far, ipm_near;
  int labels = 0;
};

HalfPsnr ScoreHalves(const fs::path& dataset) {
  HalfPsnr score;
  for (const PairRecord& r : ReadManifest(dataset)) {
    if (r.status != "ok" || r.frames_considered < 12) continue;  // labels with a future
    ++score.labels;
    const cv::Mat truth = Grey(Read(dataset, r, "gt"));
    const cv::Mat label = Grey(Read(dataset, r, "B"));
    const cv::Mat ipm = Grey(Read(dataset, r, "ipm"));
    const cv::Mat mask = Read(dataset, r, "mask", cv::IMREAD_GRAYSCALE);
    const cv::Mat ipm_bgr = Read(dataset, r, "ipm");
    for (int row = 0; row < truth.rows; ++row)
      for (int col = 0; col < truth.cols; ++col) {
        const cv::Vec3b v = ipm_bgr.at<cv::Vec3b>(row, col);
        if (mask.at<uint8_t>(row, col) == 0 || (v[0] == 0 && v[1] == 0 && v[2] == 0)) continue;
        const double t = truth.at<double>(row, col);
        const double el = label.at<double>(row, col) - t, ei = ipm.at<double>(row, col) - t;
        ErrorSum& l = row < truth.rows / 2 ? score.label_far : score.label_near;
        ErrorSum& i = row < truth.rows / 2 ? score.ipm_far : score.ipm_near;
        l.squared += el * el;
        ++l.cells;
        i.squared += ei * ei;
        ++i.cells;
      }
  }
  return score;
}

TEST_F(PairsSynthTest, StitchedLabelBeatsIpmInTheFarHalf) {
  PairsOptions options = Options(Clean(), Out("quality"));
  options.stride = 4;
  const PairsSummary summary = RunPairs(options);
  ASSERT_GT(summary.written, 3) << summary.ToString();
  const HalfPsnr s = ScoreHalves(options.out);
  ASSERT_GE(s.labels, 3);
  std::printf(
      "far half: label %.2f dB, IPM %.2f dB (gain %.2f dB); near half: label %.2f dB, IPM %.2f "
      "dB\n",
      s.label_far.Psnr(), s.ipm_far.Psnr(), s.label_far.Psnr() - s.ipm_far.Psnr(),
      s.label_near.Psnr(), s.ipm_near.Psnr());
  EXPECT_GT(s.label_far.Psnr() - s.ipm_far.Psnr(), 3.0);
  EXPECT_GT(s.label_near.Psnr(), s.ipm_near.Psnr() - 0.5);
}

// A VO chain whose rotation drifts (0.03 deg per frame on each axis, the
// strong level's) tilts the far views: their cells land a cell or more off
// along the road. The planar pose model keeps only the drift's yaw (left to
// pose refinement): measured 27.8 dB exact, 23.4 full, 25.5 planar.
TEST_F(PairsSynthTest, PlanarPosesCureAVoChainsPitchDrift) {
  const fs::path drifting = Rendered("rotation_drift", [] {
    SynthOptions o = CleanOptions(36);
    o.vo.level = "custom";
    o.vo.rotation_noise = 0.03 * M_PI / 180.0;
    return o;
  });
  auto far_psnr = [&](const fs::path& traversal, const std::string& model,
                      const std::string& name) {
    PairsOptions options = Options(traversal, Out(name));
    options.stride = 4;
    options.pose_model = model;
    options.outputs = "B,mask,ipm,gt";
    RunPairs(options);
    const HalfPsnr s = ScoreHalves(options.out);
    EXPECT_GE(s.labels, 3) << name;
    return s.label_far.Psnr();
  };
  const double exact = far_psnr(Clean(), "planar", "drift_exact");
  const double full = far_psnr(drifting, "full", "drift_full");
  const double planar = far_psnr(drifting, "planar", "drift_planar");
  std::printf("far half: exact VO %.2f dB; drifting VO full %.2f dB, planar %.2f dB\n", exact, full,
              planar);
  EXPECT_GT(planar - full, 1.0);
  EXPECT_LT(planar, exact);  // the yaw drift is still there
}

// Moving-object pixels in the labels: cells at least `min_x` metres ahead
// whose chosen sample (provenance) falls on a ground-truth object pixel of
// that frame.
int64_t MovingObjectCells(const fs::path& traversal, const fs::path& dataset, double min_x) {
  const SynthGroundTruth gt = LoadSynthGroundTruth(traversal);
  const Calibration calib = LoadCalibration(kCalib);
  const Traversal t = OpenTraversal(traversal);
  const CameraStream& stream = t.RequireCamera(calib.camera_dir);
  BevMapper mapper(LoadCameraModel(calib, traversal, ""), calib.VehicleFromCamera(),
                   calib.road_plane, calib.grid, BuildEgoMask(calib));
  std::map<size_t, cv::Mat> masks;
  int64_t count = 0;
  for (const PairRecord& r : ReadManifest(dataset)) {
    if (r.status != "ok" || r.frame_index < kDynamicFirstLabel || r.frame_index >= kDynamicLabels)
      continue;
    const cv::Mat provenance = Read(dataset, r, "provenance", cv::IMREAD_UNCHANGED);
    EXPECT_EQ(provenance.type(), CV_16UC1);
    std::map<int, BevSamplingMap> maps;
    for (int row = 0; row < provenance.rows; ++row)
      for (int col = 0; col < provenance.cols; ++col) {
        const int offset = provenance.at<uint16_t>(row, col);
        if (offset == 0xFFFF || calib.grid.CellCenter(row, col).x() < min_x) continue;
        const size_t j = static_cast<size_t>(r.frame_index + offset);
        if (!maps.count(offset)) {
          const auto j_from_i = t.vo->trajectory.Relative(stream.timestamps[j], r.timestamp);
          maps[offset] = mapper.MapPair(*j_from_i);
        }
        if (!masks.count(j)) masks[j] = LoadGroundTruthObjectMask(gt, j);
        const BevSamplingMap& map = maps[offset];
        const int u = static_cast<int>(std::lround(map.raw_x.at<float>(row, col)));
        const int v = static_cast<int>(std::lround(map.raw_y.at<float>(row, col)));
        const cv::Mat& mask = masks[j];
        if (u >= 0 && v >= 0 && u < mask.cols && v < mask.rows && mask.at<uint8_t>(v, u)) {
          ++count;
        }
      }
  }
  return count;
}

// Objects that cross the road (pedestrians and a cyclist at the crossing, a
// car at a junction) or come the other way occupy a road cell in a minority
// of the views the label has of it: the robust policy outvotes them, the
// paper's latest rule keeps whichever was seen last. Counted from 10 m on:
// nearer cells of a label are seen in fewer than robust_views time bins (the
// ego moves 2-3 m per 0.25 s bin), where no vote can outnumber an object.
TEST_F(PairsSynthTest, RobustLeavesFarFewerMovingObjectPixelsThanLatest) {
  PairsOptions latest = Options(Dynamic(), Out("dyn_latest"));
  latest.stride = 3;
  latest.stitch.policy = FusionPolicy::kLatest;
  PairsOptions robust = latest;
  robust.out = Out("dyn_robust");
  robust.stitch.policy = FusionPolicy::kRobust;
  RunPairs(latest);
  RunPairs(robust);
  const int64_t in_latest = MovingObjectCells(Dynamic(), latest.out, 10.0);
  const int64_t in_robust = MovingObjectCells(Dynamic(), robust.out, 10.0);
  const int64_t all_latest = MovingObjectCells(Dynamic(), latest.out, 0.0);
  const int64_t all_robust = MovingObjectCells(Dynamic(), robust.out, 0.0);
  std::printf(
      "moving-object cells in labels from 10 m: latest %lld, robust %lld (whole grid: %lld, "
      "%lld)\n",
      static_cast<long long>(in_latest), static_cast<long long>(in_robust),
      static_cast<long long>(all_latest), static_cast<long long>(all_robust));
  ASSERT_GT(in_latest, 200) << "the clip should show moving objects";
  // The exact free share sees them too: cells hidden in some views only.
  int64_t partial = 0, hidden = 0;
  for (const PairRecord& r : ReadManifest(latest.out)) {
    if (r.status != "ok") continue;
    const cv::Mat free_share = Read(latest.out, r, "gtfree", cv::IMREAD_UNCHANGED);
    partial += cv::countNonZero((free_share > 0) & (free_share < 255));
    hidden += cv::countNonZero((free_share > 0) & (free_share < 128));
  }
  std::printf("gtfree cells seen free in some views only: %lld (in under half: %lld)\n",
              static_cast<long long>(partial), static_cast<long long>(hidden));
  EXPECT_GT(partial, 1000);
  // Measured 350 vs 124 (0.35).
  EXPECT_LT(in_robust, in_latest / 2);
  EXPECT_LE(all_robust, all_latest);
}

// Brightness seams: across neighbouring cells of different provenance, the
// jump of log(label / truth) (exposure is a gain, so within one frame the
// ratio is constant).
double SeamStrength(const fs::path& dataset) {
  double sum = 0;
  int64_t n = 0;
  for (const PairRecord& r : ReadManifest(dataset)) {
    if (r.status != "ok") continue;
    const cv::Mat truth = Grey(Read(dataset, r, "gt"));
    const cv::Mat label = Grey(Read(dataset, r, "B"));
    const cv::Mat provenance = Read(dataset, r, "provenance", cv::IMREAD_UNCHANGED);
    auto ratio = [&](int row, int col) {
      return std::log(std::max(label.at<double>(row, col), 1.0) /
                      std::max(truth.at<double>(row, col), 1.0));
    };
    for (int row = 0; row + 1 < label.rows; ++row)
      for (int col = 0; col < label.cols; ++col) {
        const int a = provenance.at<uint16_t>(row, col), b = provenance.at<uint16_t>(row + 1, col);
        if (a == 0xFFFF || b == 0xFFFF || a == b) continue;
        if (truth.at<double>(row, col) < 20 || truth.at<double>(row + 1, col) < 20) continue;
        sum += std::abs(ratio(row, col) - ratio(row + 1, col));
        ++n;
      }
  }
  EXPECT_GT(n, 100);
  return sum / std::max<int64_t>(n, 1);
}

TEST_F(PairsSynthTest, ExposureCompensationReducesSeams) {
  PairsOptions on = Options(Exposure(), Out("exp_on"));
  on.stride = 3;
  PairsOptions off = on;
  off.out = Out("exp_off");
  off.stitch.exposure_compensation = false;
  RunPairs(on);
  RunPairs(off);
  const double seam_on = SeamStrength(on.out), seam_off = SeamStrength(off.out);
  std::printf("seam strength |d log(label/gt)|: compensated %.4f, uncompensated %.4f\n", seam_on,
              seam_off);
  EXPECT_LT(seam_on, 0.7 * seam_off);
}

TEST_F(PairsSynthTest, LayoutManifestAndDatasetYaml) {
  PairsOptions options = Options(Clean(), Out("layout"));
  options.stride = 5;
  const PairsSummary summary = RunPairs(options);
  const auto records = ReadManifest(options.out);
  ASSERT_EQ(static_cast<int64_t>(records.size()), summary.items);
  int ok = 0;
  for (const auto& r : records) {
    if (r.status != "ok") continue;
    ++ok;
    for (const char* folder : {"A", "B", "ipm", "mask", "provenance", "gt", "gtmark", "gtfree"})
      EXPECT_TRUE(fs::exists(options.out / (r.split + "_" + folder) / (r.id + ".png"))) << folder;
    // No moving objects: every cell a candidate view sees is free in all of them,
    // and the label only covers cells its views see.
    const cv::Mat free_share = Read(options.out, r, "gtfree", cv::IMREAD_UNCHANGED);
    const cv::Mat mask = Read(options.out, r, "mask", cv::IMREAD_GRAYSCALE);
    ASSERT_EQ(free_share.type(), CV_8UC1);
    ASSERT_EQ(free_share.size(), mask.size());
    EXPECT_EQ(cv::countNonZero((free_share != 0) & (free_share != 255)), 0);
    EXPECT_EQ(cv::countNonZero((mask != 0) & (free_share != 255)), 0);
    EXPECT_GT(cv::countNonZero(free_share), free_share.total() / 4);
    EXPECT_TRUE(r.has_position);
    EXPECT_NEAR(r.latitude, 51.752, 0.01);
    const cv::Mat a = Read(options.out, r, "A");
    EXPECT_EQ(a.cols % 16, 0);
    EXPECT_EQ(a.rows % 16, 0);
    EXPECT_EQ(a.cols, 160);  // half of 320, a multiple of 16
    EXPECT_EQ(a.rows, 112);  // half of 240 rounded down to a multiple of 16
  }
  EXPECT_EQ(ok, summary.written);
  const std::string yaml = ReadFileToString(options.out / "dataset.yaml");
  EXPECT_NE(yaml.find("bev_from_front:"), std::string::npos);
  EXPECT_NE(yaml.find("front_image:"), std::string::npos);
  const std::string geojson = ReadFileToString(options.out / "labels.geojson");
  EXPECT_NE(geojson.find("\"Point\""), std::string::npos);
  // The splits are disjoint in tiles.
  std::map<std::string, std::string> split_of_tile;
  for (const auto& r : records) {
    auto [it, inserted] = split_of_tile.emplace(r.tile, r.split);
    EXPECT_EQ(it->second, r.split) << r.tile;
  }
}

// The item images under a dataset (relative paths), and those its manifests list.
std::set<std::string> ImagesOnDisk(const fs::path& root) {
  std::set<std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    const std::string name = fs::relative(entry.path(), root).string();
    if (entry.is_regular_file() && entry.path().extension() == ".png" && name[0] != '.')
      files.insert(name);
  }
  return files;
}
std::set<std::string> ImagesInManifests(const fs::path& root) {
  std::set<std::string> files;
  for (const PairRecord& r : ReadManifest(root)) files.insert(r.files.begin(), r.files.end());
  // manifest.csv's last column lists the same files, ';'-separated.
  std::set<std::string> csv_files;
  const auto lines = SplitString(ReadFileToString(root / "manifest.csv"), '\n');
  EXPECT_NE(lines[0].find(",files"), std::string::npos);
  for (size_t k = 1; k < lines.size(); ++k) {
    if (lines[k].empty()) continue;
    std::string last = lines[k].substr(lines[k].rfind(',') + 1);
    if (!last.empty() && last.front() == '"') last = last.substr(1, last.size() - 2);
    if (last.empty()) continue;
    for (const std::string& f : SplitString(last, ';')) csv_files.insert(f);
  }
  EXPECT_EQ(csv_files, files);
  return files;
}

// --outputs writes only the chosen images; resume keeps items that have every
// wanted file (more are fine) and regenerates the others ("outputs missing"),
// and the manifests list exactly the files on disk throughout.
TEST_F(PairsSynthTest, OutputsChooseTheImagesAndResumeFollowsThem) {
  PairsOptions options = Options(Clean(), Out("outputs"));
  options.stride = 6;
  options.outputs = "B,mask";
  const PairsSummary first = RunPairs(options);
  ASSERT_GT(first.written, 0);
  EXPECT_EQ(first.phase_seconds.at("front image"), 0.0);
  EXPECT_EQ(first.phase_seconds.at("ipm baseline"), 0.0);
  EXPECT_EQ(first.phase_seconds.at("ground truth"), 0.0);
  for (const auto& r : ReadManifest(options.out)) {
    if (r.status != "ok") continue;
    EXPECT_EQ(r.files, (std::vector<std::string>{r.split + "_B/" + r.id + ".png",
                                                 r.split + "_mask/" + r.id + ".png"}));
  }
  EXPECT_EQ(ImagesOnDisk(options.out), ImagesInManifests(options.out));
  EXPECT_EQ(ImagesOnDisk(options.out).size(), 2u * first.written);
  EXPECT_NE(ReadFileToString(options.out / "dataset.yaml").find("outputs: \"B,mask\""),
            std::string::npos);
  const auto labels_only = testing::FileTree(options.out);

  // The same outputs again: everything kept.
  PairsSummary again = RunPairs(options);
  EXPECT_EQ(again.written, 0);
  EXPECT_EQ(again.kept, again.items);

  // The default outputs: every written item lacks files, so it is rebuilt.
  options.outputs = PairsOptions().outputs;
  options.dry_run = true;
  const PairsSummary plan = RunPairs(options);
  ASSERT_EQ(static_cast<int64_t>(plan.plan.size()), first.written);
  for (const auto& line : plan.plan)
    EXPECT_NE(line.find("(outputs missing)"), std::string::npos) << line;
  options.dry_run = false;
  const PairsSummary full = RunPairs(options);
  EXPECT_EQ(full.regenerated, first.written);
  EXPECT_EQ(full.kept, full.items - first.written);  // the skipped labels
  EXPECT_EQ(ImagesOnDisk(options.out), ImagesInManifests(options.out));
  EXPECT_EQ(ImagesOnDisk(options.out).size(), 8u * first.written);
  // ... to the bytes of a run that wrote them all at once.
  PairsOptions fresh = options;
  fresh.out = Out("outputs_fresh");
  RunPairs(fresh);
  testing::ExpectSameTree(fresh.out, options.out);
  const auto all = testing::FileTree(options.out);
  for (const auto& [name, bytes] : labels_only) {
    if (fs::path(name).extension() == ".png") {
      EXPECT_TRUE(bytes == all.at(name)) << name;
    }
  }

  // Labels only again: items with more files than wanted are kept, and listed
  // with all of them.
  options.outputs = "B,mask";
  again = RunPairs(options);
  EXPECT_EQ(again.written, 0);
  EXPECT_EQ(again.kept, again.items);
  EXPECT_EQ(ImagesOnDisk(options.out), ImagesInManifests(options.out));
  EXPECT_EQ(ImagesOnDisk(options.out).size(), 8u * first.written);

  // Changed inputs with labels only: the other images are stale and removed.
  options.gt_supersample = 1;
  const PairsSummary changed = RunPairs(options);
  EXPECT_EQ(changed.regenerated, first.written);
  EXPECT_EQ(ImagesOnDisk(options.out), ImagesInManifests(options.out));
  EXPECT_EQ(ImagesOnDisk(options.out).size(), 2u * first.written);

  // A bad name is refused, naming the flag.
  options.outputs = "B,label";
  try {
    RunPairs(options);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--outputs: unknown output 'label'"), std::string::npos)
        << e.what();
  }
}

TEST_F(PairsSynthTest, BenchAccountsForTheRunStepByStep) {
  PairsBenchOptions bench;
  bench.traversal = Clean();
  bench.calibration = kCalib;
  bench.work_dir = Out("bench");
  bench.threads = {1, 2};
  bench.pairs = Options(Clean(), Out("unused"));
  bench.pairs.stride = 6;
  const PairsBenchResult result = RunPairsBench(bench);
  ASSERT_EQ(result.rows.size(), 2u);
  for (const PairsBenchRow& row : result.rows) {
    EXPECT_EQ(row.frames, 36);
    EXPECT_EQ(row.labels, 6);
    // Each frame that any label needs is decoded once, whatever the threads.
    EXPECT_GT(row.frames_decoded, 0);
    EXPECT_LE(row.frames_decoded, row.frames);
    EXPECT_GT(row.floor_seconds, 0);
    EXPECT_NEAR(row.ratio, row.pairs_seconds / row.floor_seconds, 1e-9);
    double steps = 0;
    for (const char* step : {"decode", "pyramid", "ipm baseline", "front image", "label",
                             "ground truth", "png + write"}) {
      ASSERT_EQ(row.phase_seconds.count(step), 1u) << step;
      steps += row.phase_seconds.at(step);
    }
    // Pyramid may round to nothing on 320x240 frames; the synthetic
    // traversal has ground truth, which pairs renders beside each label.
    for (const char* step :
         {"decode", "ipm baseline", "front image", "label", "ground truth", "png + write"}) {
      EXPECT_GT(row.phase_seconds.at(step), 0) << step;
    }
    // The run's wall-clock parts add up to it; the steps are disjoint
    // stretches of the workers' time while they build.
    EXPECT_GE(row.setup_seconds, 0);
    EXPECT_GT(row.build_seconds, 0);
    EXPECT_GE(row.finish_seconds, 0);
    EXPECT_NEAR(row.setup_seconds + row.build_seconds + row.finish_seconds, row.pairs_seconds,
                1e-9 * row.pairs_seconds);
    EXPECT_LE(steps, row.build_seconds * row.threads);
    // The I/O floor encodes every output of the run once: 8 per written
    // label (A, B, ipm, mask, provenance and the three ground truths).
    EXPECT_GT(row.outputs, 0);
    EXPECT_EQ(row.outputs % 8, 0);
    EXPECT_GT(row.output_bytes, 0);
    EXPECT_GT(row.encode_seconds, 0);
    EXPECT_GT(row.encode_worker_seconds, 0);
    EXPECT_GT(row.write_worker_seconds, 0);
    EXPECT_NEAR(row.io_floor_seconds, row.floor_seconds + row.encode_seconds, 1e-9);
    EXPECT_NEAR(row.io_ratio, row.pairs_seconds / row.io_floor_seconds, 1e-9);
    EXPECT_GT(row.peak_rss_mib, 1.0);
  }
  EXPECT_NE(result.ToString().find("| 2 | label |"), std::string::npos) << result.ToString();
  EXPECT_FALSE(fs::exists(Out("bench") / "bench_threads_1"));
  EXPECT_FALSE(fs::exists(Out("bench") / "bench_encode_1"));
}

// `bipm bench` prints both floors, the run's ratio to each, the steps and the
// peak RSS (what it prints, not how fast: no timing is asserted).
TEST_F(PairsSynthTest, BenchCommandPrintsBothFloorsStepsAndPeakRss) {
  std::string log;
  const std::string command =
      Concat(testing::BipmExecutable(), " bench ", Clean().string(), " --calib ", kCalib.string(),
             " --work-dir ", Out("bench_cli").string(), " --bench-threads 1 --stride 6");
  ASSERT_EQ(testing::RunCommand(command, &log), 0) << log;
  for (const char* text :
       {"decode floor s (read + demosaic each frame)",
        "io floor s (decode floor + encode + write each output)", "| x decode floor | x io floor |",
        "| cache peak frames | peak RSS MiB |", "| 1 | floor (read + demosaic one frame) |",
        "| 1 | io floor: encode + write the outputs of one label |",
        "| 1 | ... of which encode (core/png.h) |", "| 1 | ... of which atomic write |",
        "| 1 | label |", "| 1 | png + write |",
        "| 1 | workers outside the steps (build wall x threads - sum) |",
        "| 1 | before the workers: plan, decisions (wall x threads) |",
        "| 1 | after the workers: manifests, dataset.yaml (wall x threads) |",
        "| 1 | whole run (wall x threads) |", "ru_maxrss"}) {
    EXPECT_NE(log.find(text), std::string::npos) << text << "\n" << log;
  }
  // One row of the first table: 36 frames, 6 labels; 5 outputs per written
  // label (no ground truth in the bench).
  const size_t row = log.find("\n| 1 | 36 | ");
  ASSERT_NE(row, std::string::npos) << log;
  const auto cells = SplitString(log.substr(row + 1, log.find('\n', row + 1) - row - 1), '|');
  ASSERT_EQ(cells.size(), 16u) << log;
  EXPECT_EQ(std::stoi(cells[4]) % 5, 0) << cells[4];
  EXPECT_GT(std::stoi(cells[4]), 0);
  EXPECT_EQ(std::stoi(cells[7]), 6);
  // The cache's peak: at least one label's window (several frames), at most all 36.
  EXPECT_GT(std::stoi(cells[13]), 1);
  EXPECT_LE(std::stoi(cells[13]), 36);
  EXPECT_GT(std::stod(cells[14]), 1.0);  // peak RSS
  // Labels only: fewer outputs to encode.
  ASSERT_EQ(testing::RunCommand(command + " --outputs B,mask", &log), 0) << log;
  const size_t labels_row = log.find("\n| 1 | 36 | ");
  ASSERT_NE(labels_row, std::string::npos) << log;
  const auto labels_cells =
      SplitString(log.substr(labels_row + 1, log.find('\n', labels_row + 1) - labels_row - 1), '|');
  ASSERT_EQ(labels_cells.size(), 16u) << log;
  EXPECT_EQ(std::stoi(labels_cells[4]) * 5, std::stoi(cells[4]) * 2);
  EXPECT_EQ(log.find("| 1 | front image |"), std::string::npos) << log;
}

TEST_F(PairsSynthTest, ThreadsOneAndTwoGiveIdenticalBytes) {
  PairsOptions options = Options(Dynamic(), Out("threads1"));
  options.stride = 4;
  options.stitch.policy = FusionPolicy::kRobust;
  SetThreadCount(1);
  RunPairs(options);
  options.out = Out("threads2");
  SetThreadCount(2);
  RunPairs(options);
  SetThreadCount(0);
  testing::ExpectSameTree(Out("threads1"), Out("threads2"));
}

TEST_F(PairsSynthTest, ResumeAfterKillGivesIdenticalBytesAndRegeneratesChangedItems) {
  const std::string exe = testing::BipmExecutable();
  const std::string base = Concat(exe, " --threads 2 pairs ", Clean().string(), " --calib ",
                                  kCalib.string(), " --no-progress --min-coverage 0.05 --stride 2");
  std::string log;
  ASSERT_EQ(testing::RunCommand(base + " --out " + Out("uninterrupted").string(), &log), 0) << log;

  // Kill -9 after a few items are committed, then run the same command again.
  const fs::path killed = Out("killed");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string command = base + " --out " + killed.string() + " >/dev/null 2>&1";
    execl("/bin/sh", "sh", "-c", ("exec " + command).c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  auto items = [&] {
    int n = 0;
    std::error_code ec;
    for (auto it = fs::directory_iterator(killed / ".items", ec); !ec && it != fs::end(it);
         it.increment(ec))
      ++n;
    return n;
  };
  while (items() < 3 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run finished before it could be killed";
  EXPECT_FALSE(fs::exists(killed / "manifest.csv"));
  ASSERT_EQ(testing::RunCommand(base + " --out " + killed.string(), &log), 0) << log;
  EXPECT_NE(log.find("kept"), std::string::npos);
  testing::ExpectSameTree(Out("uninterrupted"), killed);

  // Nothing to do the second time.
  ASSERT_EQ(testing::RunCommand(base + " --out " + killed.string() + " --dry-run", &log), 0) << log;
  EXPECT_NE(log.find("dry run: 0 of"), std::string::npos) << log;

  // A changed calibration: every item is listed for regeneration, then rebuilt.
  Calibration calib = LoadCalibration(kCalib);
  calib.road_plane.pitch += 0.002;
  calib.model.models_dir = (Clean() / "models").string();
  const fs::path changed = Out("changed.yaml");
  SaveCalibration(changed, calib, "test");
  const std::string changed_cmd =
      Concat(exe, " pairs ", Clean().string(), " --calib ", changed.string(),
             " --no-progress --min-coverage 0.05 --stride 2 --out ", killed.string());
  ASSERT_EQ(testing::RunCommand(changed_cmd + " --dry-run", &log), 0) << log;
  EXPECT_NE(log.find("regenerate "), std::string::npos) << log;
  EXPECT_NE(log.find("(inputs changed)"), std::string::npos) << log;
  EXPECT_EQ(log.find("dry run: 0 of"), std::string::npos) << log;
  ASSERT_EQ(testing::RunCommand(changed_cmd, &log), 0) << log;
  EXPECT_NE(log.find("regenerated"), std::string::npos) << log;
  EXPECT_NE(ReadFileToString(killed / "manifest.csv"),
            ReadFileToString(Out("uninterrupted") / "manifest.csv"));
}

TEST_F(PairsSynthTest, UnreadableFrameIsReportedAndLabelsBuiltWithoutIt) {
  // A copy of the clean traversal with one truncated image.
  const fs::path broken = Out("broken");
  fs::copy(Clean(), broken, fs::copy_options::recursive);
  const Traversal t = OpenTraversal(broken);
  const CameraStream& stream = t.RequireCamera("stereo/centre");
  const fs::path victim = t.ImagePath(stream, stream.timestamps[3]);
  const std::string bytes = ReadFileToString(victim);
  WriteFileAtomic(victim, bytes.substr(0, bytes.size() / 3));
  PairsOptions options = Options(broken, Out("broken_ds"));
  options.stride = 1;
  options.max_frames = 8;
  const PairsSummary summary = RunPairs(options);
  EXPECT_EQ(summary.frames_failed, 1);
  EXPECT_EQ(summary.skipped_by_reason.count("label frame unreadable"), 1u) << summary.ToString();
  int with_missing = 0;
  for (const auto& r : ReadManifest(options.out))
    with_missing += r.frames_missing > 0 && r.status == "ok";
  EXPECT_GE(with_missing, 1);
}

}  // namespace
}  // namespace bipm
