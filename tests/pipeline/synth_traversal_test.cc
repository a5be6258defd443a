// A whole `test`-preset traversal: written once, read back with the project's
// RobotCar readers, compared with the ground truth.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "core/files.h"
#include "core/parallel.h"
#include "pipeline/synth.h"
#include "robotcar/extrinsics.h"
#include "robotcar/image.h"
#include "robotcar/ins.h"
#include "robotcar/timestamps.h"
#include "robotcar/traversal.h"
#include "robotcar/vo.h"
#include "synth/ground_truth.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

class SynthTraversal : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir("bipm_synth");
    options_ = SynthPreset("test");
    options_.objects.count = 4;
    report_ = RunSynth(options_, dir_->path());
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static const fs::path& root() { return dir_->path(); }
  static testing::TempDir* dir_;
  static SynthOptions options_;
  static SynthReport report_;
};
testing::TempDir* SynthTraversal::dir_ = nullptr;
SynthOptions SynthTraversal::options_;
SynthReport SynthTraversal::report_;

double TranslationError(const Pose& a, const Pose& b) {
  return (a.translation() - b.translation()).norm();
}

TEST_F(SynthTraversal, ReadBackByTheRobotcarReaders) {
  EXPECT_EQ(report_.frames, options_.drive.frames);
  OpenTraversalOptions open;
  open.extrinsics_dir = root() / "extrinsics";
  const Traversal t = OpenTraversal(root(), open);
  for (const auto& p : t.problems) ADD_FAILURE() << p.ToString();
  const CameraStream& centre = t.RequireCamera("stereo/centre");
  ASSERT_EQ(centre.timestamps.size(), static_cast<size_t>(options_.drive.frames));
  EXPECT_EQ(centre.timestamps.front(), options_.drive.start_timestamp);
  EXPECT_EQ(centre.timestamps[1] - centre.timestamps[0], 62500);  // 16 Hz
  EXPECT_EQ(centre.chunks.front(), 1);
  EXPECT_EQ(centre.chunks.back(), 1 + (options_.drive.frames - 1) / options_.drive.chunk_frames);
  ASSERT_TRUE(t.vo && t.ins && t.gps);
  EXPECT_TRUE(t.vo->problems.empty());
  EXPECT_TRUE(t.vo->break_rows.empty());
  EXPECT_EQ(t.ins->rows_not_good, 0u);
  EXPECT_TRUE(t.ins_extrinsics_applied);

  // Every image decodes at the right size; its mosaic is not flat.
  for (size_t i = 0; i < centre.timestamps.size(); i += 7) {
    const cv::Mat bgr = LoadBayerImage(t.ImagePath(centre, centre.timestamps[i]),
                                       DefaultBayerPattern("stereo/centre"), 320, 240);
    cv::Scalar mean, stddev;
    cv::meanStdDev(bgr, mean, stddev);
    EXPECT_GT(stddev[0], 5.0);
  }
  // The SDK camera model loads with the intrinsics of the options.
  const auto camera = LoadSdkCameraModel(root() / "models", "stereo_narrow_left", 320, 240);
  const auto k = options_.Intrinsics();
  EXPECT_NEAR(camera->K()(0, 0), k[0], 1e-5);
  EXPECT_NEAR(camera->K()(1, 2), k[3], 1e-5);
  EXPECT_LT(
      (camera->image_from_camera().inverse().matrix() - RobotcarCameraFromImage().matrix()).norm(),
      1e-9);
  EXPECT_LT(
      (ReadExtrinsics(root() / "extrinsics" / "stereo.txt").matrix() - Pose::Identity().matrix())
          .norm(),
      1e-12);
}

TEST_F(SynthTraversal, VoChainedAsTheSdkReproducesGroundTruth) {
  const VoData vo = ReadVo(root() / "vo" / "vo.csv");
  const SynthGroundTruth gt = LoadSynthGroundTruth(root());
  ASSERT_EQ(vo.rows.size(), gt.timestamps.size() - 1);
  EXPECT_EQ(vo.rows.front().destination_timestamp, gt.timestamps.front());
  for (size_t i = 0; i < gt.timestamps.size(); ++i) {
    const auto pose = vo.trajectory.At(gt.timestamps[i]);
    ASSERT_TRUE(pose);
    const Pose expected = gt.world_from_vehicle.front().inverse() * gt.world_from_vehicle[i];
    EXPECT_LT(TranslationError(*pose, expected), 1e-6) << i;
    EXPECT_LT(RotationAngleBetween(*pose, expected), 1e-7) << i;
  }
  // The stop: consecutive identical poses.
  int stationary = 0;
  for (const auto& row : vo.rows) {
    stationary += std::abs(row.xyzrpy[0]) < 1e-9 && std::abs(row.xyzrpy[5]) < 1e-12;
  }
  EXPECT_GE(stationary, 3);
}

TEST_F(SynthTraversal, InsWithExtrinsicsReproducesGroundTruth) {
  const Pose vehicle_from_ins = ReadExtrinsics(root() / "extrinsics" / "ins.txt");
  EXPECT_LT(
      (vehicle_from_ins.matrix() - PoseFromXyzRpy(options_.geo.ins_extrinsics).matrix()).norm(),
      1e-8);
  const InsData ins = ReadIns(root() / "gps" / "ins.csv", vehicle_from_ins);
  EXPECT_TRUE(ins.problems.empty());
  const SynthGroundTruth gt = LoadSynthGroundTruth(root());
  // At the INS samples the chained poses are exact (world = first INS sample).
  const double first = gt.scene->TimeOf(ins.rows.front().timestamp);
  const Pose world0 = gt.scene->WorldFromVehicle(first);
  for (size_t i = 0; i < ins.rows.size(); i += 3) {
    const auto pose = ins.trajectory.At(ins.rows[i].timestamp);
    ASSERT_TRUE(pose);
    const Pose expected =
        world0.inverse() * gt.scene->WorldFromVehicle(gt.scene->TimeOf(ins.rows[i].timestamp));
    EXPECT_LT(TranslationError(*pose, expected), 1e-4) << i;
    EXPECT_LT(RotationAngleBetween(*pose, expected), 1e-6) << i;
  }
  // At the camera frames only the readers' interpolation between 50 Hz samples differs.
  const int64_t t0 = gt.timestamps.front();
  for (size_t i = 0; i < gt.timestamps.size(); i += 5) {
    const auto relative = ins.trajectory.Relative(t0, gt.timestamps[i]);
    ASSERT_TRUE(relative);
    const Pose expected = gt.world_from_vehicle.front().inverse() * gt.world_from_vehicle[i];
    EXPECT_LT(TranslationError(*relative, expected), 2e-2) << i;
    EXPECT_LT(RotationAngleBetween(*relative, expected), 3e-3) << i;
  }
  // Latitude/longitude start at the configured origin (the INS sits 1.7 m behind the camera).
  EXPECT_NEAR(ins.rows.front().latitude, options_.geo.origin_latitude, 1e-3);
  EXPECT_NEAR(ins.rows.front().longitude, options_.geo.origin_longitude, 1e-3);
  EXPECT_EQ(ins.rows.front().status, "INS_SOLUTION_GOOD");
}

TEST_F(SynthTraversal, GroundTruthBevOfFrameZeroAgreesWithTheOrthophoto) {
  const SynthGroundTruth gt = LoadSynthGroundTruth(root());
  const OrthophotoGeoreference geo = ReadOrthophotoGeoreference(root() / "gt" / "orthophoto.yaml");
  const cv::Mat ortho = cv::imread((root() / "gt" / "orthophoto.png").string(), cv::IMREAD_COLOR);
  const cv::Mat ortho_marks =
      cv::imread((root() / "gt" / "markings.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(ortho.cols, geo.width);
  ASSERT_EQ(ortho.rows, geo.height);
  ASSERT_EQ(ortho_marks.size(), ortho.size());
  // Frame 0 heads north with the road frame at the vehicle's foot point, so a
  // BEV grid with the orthophoto's resolution and phase samples exactly its pixels.
  const Pose world_from_road = gt.world_from_vehicle[0] * gt.road_plane.VehicleFromRoad();
  ASSERT_LT(world_from_road.linear().col(0).head<2>().y(), 1e-9);
  const Eigen::Vector3d origin = world_from_road.translation();
  BevGrid grid;
  grid.resolution = geo.resolution;
  const Eigen::Vector2d cell = geo.PixelOf(origin.x() + 20.0, origin.y() - 6.0);
  const int r0 = static_cast<int>(std::lround(cell.y())),
            c0 = static_cast<int>(std::lround(cell.x()));
  grid.x_max = geo.x_max - r0 * geo.resolution - origin.x();
  grid.x_min = grid.x_max - 320 * geo.resolution;
  grid.y_min = geo.y_min + c0 * geo.resolution - origin.y();
  grid.y_max = grid.y_min + 240 * geo.resolution;
  const cv::Mat bev =
      RenderGroundTruthBev(gt, 0, gt.road_plane, grid, options_.gt.orthophoto_supersample);
  const cv::Mat marks =
      RenderGroundTruthMarkingBev(gt, 0, gt.road_plane, grid, options_.gt.orthophoto_supersample);
  ASSERT_EQ(bev.rows, 320);
  ASSERT_EQ(bev.cols, 240);
  ASSERT_TRUE(r0 >= 0 && c0 >= 0 && r0 + 320 <= ortho.rows && c0 + 240 <= ortho.cols);
  const cv::Mat ortho_crop = ortho(cv::Rect(c0, r0, 240, 320));
  const cv::Mat marks_crop = ortho_marks(cv::Rect(c0, r0, 240, 320));
  cv::Mat diff;
  cv::absdiff(bev, ortho_crop, diff);
  diff = diff.reshape(1);
  EXPECT_LT(cv::mean(diff)[0], 0.05);
  EXPECT_GT(cv::countNonZero(diff == 0), 0.995 * diff.total());
  EXPECT_GT(cv::countNonZero(marks), 100);  // the crop has paint
  EXPECT_LT(cv::countNonZero(marks != marks_crop), 0.002 * marks.total());
}

TEST_F(SynthTraversal, ImageObjectMasksAndBevFootprints) {
  const SynthGroundTruth gt = LoadSynthGroundTruth(root());
  int frames_with_objects = 0;
  for (size_t i = 0; i < gt.timestamps.size(); i += 6) {
    const cv::Mat mask = LoadGroundTruthObjectMask(gt, i);
    frames_with_objects += cv::countNonZero(mask) > 0;
  }
  EXPECT_GT(frames_with_objects, 2);
  BevGrid grid;  // defaults: 4..29.6 m ahead, +-6.4 m
  const cv::Mat footprint = RenderGroundTruthObjectBev(gt, 0, gt.road_plane, grid);
  EXPECT_GT(cv::countNonZero(footprint), 50);  // the car ahead in the next lane
  const cv::Mat bonnet =
      cv::imread((root() / "gt" / "bonnet_mask.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_GT(cv::countNonZero(bonnet), 0);
}

TEST_F(SynthTraversal, SynthYamlRecreatesTheSceneAndEditsAreCaught) {
  const std::string yaml = ReadFileToString(root() / "synth.yaml");
  const SynthOptions back = SynthOptionsFromYaml(yaml, "synth.yaml");
  EXPECT_EQ(SynthOptionsToYaml(back), SynthOptionsToYaml(options_));
  testing::TempDir copy;
  fs::copy(root() / "gt", copy.path() / "gt", fs::copy_options::recursive);
  SynthOptions edited = options_;
  edited.drive.speed_start += 1.0;
  WriteFileAtomic(copy.path() / "synth.yaml", SynthOptionsToYaml(edited));
  EXPECT_THROW(LoadSynthGroundTruth(copy.path()), InputError);
}

// Frames render in parallel (over frames and rows); every written byte must
// still be the same whatever the thread count.
TEST(SynthDeterminism, WholeTraversalIsByteIdenticalWithOneAndTwoThreads) {
  SynthOptions o = SynthPreset("test");
  o.drive.frames = 8;
  o.objects.count = 6;
  o.lighting.exposure_jitter = 0.1;
  testing::TempDir dir;
  SetThreadCount(1);
  RunSynth(o, dir.path() / "one");
  SetThreadCount(2);
  RunSynth(o, dir.path() / "two");
  SetThreadCount(0);
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir.path() / "one")) {
    if (!entry.is_regular_file()) continue;
    const fs::path relative = fs::relative(entry.path(), dir.path() / "one");
    ASSERT_TRUE(fs::exists(dir.path() / "two" / relative)) << relative;
    EXPECT_TRUE(ReadFileToString(entry.path()) == ReadFileToString(dir.path() / "two" / relative))
        << relative << " differs";
    ++files;
  }
  EXPECT_GT(files, 2u * 8 + 10);
}

TEST(SynthCli, SynthAndSynthGtCommands) {
  testing::TempDir dir;
  std::string output;
  const std::string exe = testing::BipmExecutable();
  const fs::path out = dir.path() / "t";
  ASSERT_EQ(testing::RunCommand(
                exe + " --log-level warning synth --preset test --frames 6 --out " + out.string(),
                &output),
            0)
      << output;
  EXPECT_TRUE(fs::exists(out / "stereo.timestamps"));
  const fs::path png = dir.path() / "bev.png";
  ASSERT_EQ(testing::RunCommand(exe + " synth-gt " + out.string() + " --frame 3 --out " +
                                    png.string() + " --grid 4 14 -3 3 0.05",
                                &output),
            0)
      << output;
  const cv::Mat bev = cv::imread(png.string(), cv::IMREAD_COLOR);
  EXPECT_EQ(bev.rows, 200);
  EXPECT_EQ(bev.cols, 120);
  EXPECT_NE(testing::RunCommand(
                exe + " synth-gt " + out.string() + " --frame 99 --out " + png.string(), &output),
            0);
  EXPECT_NE(output.find("out of range"), std::string::npos) << output;
  ASSERT_EQ(testing::RunCommand(exe + " synth --preset test --bench 2", &output), 0) << output;
  EXPECT_NE(output.find("frames/s"), std::string::npos);
}

}  // namespace
}  // namespace bipm
