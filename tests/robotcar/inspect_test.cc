// Traversal opening and `bipm info` on tiny generated traversals, clean and
// with planted faults.
#include "robotcar/inspect.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "camera/sdk_model.h"
#include "robotcar/tiny_traversal.h"
#include "robotcar/traversal.h"
#include "testing/option_fields_testing.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::DumpProblems;
using testing::HasProblem;

namespace fs = std::filesystem;
using testing::WriteText;

void WriteModels(const fs::path& dir, int width, int height) {
  fs::create_directories(dir);
  SdkIntrinsics intrinsics;
  intrinsics.fx = intrinsics.fy = 50;
  intrinsics.cx = width / 2.0;
  intrinsics.cy = height / 2.0;
  intrinsics.camera_from_image = RobotcarCameraFromImage();
  WriteSdkIntrinsics(dir / "stereo_narrow_left.txt", intrinsics);
  std::vector<double> x, y;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      x.push_back(u);
      y.push_back(v);
    }
  }
  WriteSdkLut(dir / "stereo_narrow_left_distortion_lut.bin", x, y);
}

TEST(Traversal, OpensATinyTraversal) {
  testing::TempDir dir;
  testing::TinyTraversalSpec spec;
  testing::WriteTinyTraversal(dir.path(), spec);
  const Traversal traversal = OpenTraversal(dir.path());
  EXPECT_TRUE(traversal.problems.empty()) << DumpProblems(traversal.problems);
  ASSERT_EQ(traversal.cameras.size(), 1u);
  const CameraStream& camera = traversal.RequireCamera("stereo/centre");
  EXPECT_EQ(camera.timestamps, testing::TinyFrameTimes(spec));
  EXPECT_EQ(camera.chunks[9], 2);
  EXPECT_EQ(traversal.ImagePath(camera, camera.timestamps[0]),
            dir.path() / "stereo" / "centre" / (std::to_string(spec.start) + ".png"));
  EXPECT_EQ(traversal.FindCamera("mono_left"), nullptr);
  EXPECT_THROW(traversal.RequireCamera("mono_left"), Error);
  ASSERT_TRUE(traversal.vo);
  EXPECT_EQ(traversal.vo->rows.size(), 15u);
  ASSERT_TRUE(traversal.ins);
  ASSERT_TRUE(traversal.gps);
  EXPECT_FALSE(traversal.ins_extrinsics_applied);
  // INS moves north at spec.speed: the vehicle's x (heading 0) advances.
  const auto relative = traversal.ins->trajectory.Relative(spec.start, spec.start + 1000000);
  ASSERT_TRUE(relative);
  EXPECT_NEAR(relative->translation().x(), spec.speed, 0.02);
  EXPECT_THROW(OpenTraversal(dir.path() / "nope"), Error);
  EXPECT_THROW(OpenTraversal(dir.path() / "stereo.timestamps"), Error);
}

TEST(Traversal, CameraWithoutTimestampsIsListedFromItsDirectory) {
  testing::TempDir dir;
  testing::TinyTraversalSpec spec;
  spec.vo = spec.ins = spec.gps = false;
  testing::WriteTinyTraversal(dir.path(), spec);
  fs::remove(dir.path() / "stereo.timestamps");
  fs::create_directories(dir.path() / "mono_rear");  // empty: ignored with a problem
  const Traversal traversal = OpenTraversal(dir.path());
  ASSERT_EQ(traversal.cameras.size(), 1u);
  EXPECT_EQ(traversal.cameras[0].timestamps, testing::TinyFrameTimes(spec));
  EXPECT_TRUE(HasProblem(traversal.problems, dir.path() / "stereo.timestamps", 0,
                         "listed from the directory"))
      << DumpProblems(traversal.problems);
  EXPECT_TRUE(HasProblem(traversal.problems, dir.path() / "mono_rear", 0, "no <timestamp>.png"))
      << DumpProblems(traversal.problems);
}

TEST(Inspect, CleanTraversalSummary) {
  testing::TempDir dir;
  testing::TinyTraversalSpec spec;
  const fs::path root = dir.path() / "traversal";
  testing::WriteTinyTraversal(root, spec);
  WriteModels(dir.path() / "models", spec.width, spec.height);
  InspectOptions options;
  options.traversal_dir = root;
  options.models_dir = dir.path() / "models";
  options.check_images = true;
  const TraversalReport report = InspectTraversal(options);
  EXPECT_TRUE(report.ok());
  EXPECT_TRUE(report.problems.empty()) << DumpProblems(report.problems);
  ASSERT_EQ(report.cameras.size(), 1u);
  const CameraReport& camera = report.cameras[0];
  EXPECT_EQ(camera.frames, 16u);
  EXPECT_EQ(camera.first_timestamp, spec.start);
  EXPECT_EQ(camera.last_timestamp, spec.start + 15 * spec.period);
  EXPECT_EQ(camera.median_period_us, spec.period);
  EXPECT_NEAR(camera.frame_rate_hz, 16.0, 1e-9);
  EXPECT_TRUE(camera.gaps.empty());
  EXPECT_EQ(camera.images_missing, 0u);
  EXPECT_EQ(camera.images_checked, 16u);
  EXPECT_EQ(camera.images_bad, 0u);
  EXPECT_EQ(camera.image_width, 64);
  EXPECT_EQ(camera.image_height, 48);
  EXPECT_EQ(camera.model_name, "stereo_narrow_left");
  EXPECT_TRUE(camera.model_ok) << camera.model_status;
  EXPECT_EQ(camera.bayer_pattern, "GBRG");
  // VO starts at the first frame (identity there) and covers every frame.
  EXPECT_DOUBLE_EQ(camera.vo_coverage, 1.0);
  EXPECT_DOUBLE_EQ(camera.ins_coverage, 1.0);
  EXPECT_DOUBLE_EQ(camera.gps_coverage, 1.0);
  EXPECT_EQ(report.vo.rows, 15u);
  EXPECT_EQ(report.vo.chain_breaks, 0u);
  EXPECT_TRUE(report.ins.loaded);
  EXPECT_NEAR(report.ins.rate_hz, 50.0, 1e-6);
  EXPECT_TRUE(report.gps.loaded);
  const std::string text = FormatTraversalReport(report);
  EXPECT_NE(text.find("stereo/centre: 16 frames"), std::string::npos) << text;
  EXPECT_NE(text.find("frame rate 16.00 Hz"), std::string::npos) << text;
  EXPECT_NE(text.find("2014-12-12"), std::string::npos) << text;
  EXPECT_NE(text.find("Result: usable, 0 warnings"), std::string::npos) << text;
}

TEST(Inspect, NamesEveryPlantedFault) {
  testing::TempDir dir;
  testing::TinyTraversalSpec spec;
  spec.frames = 24;
  const fs::path root = dir.path() / "traversal";
  testing::WriteTinyTraversal(root, spec);
  const auto times = testing::TinyFrameTimes(spec);
  const fs::path images = root / "stereo" / "centre";
  const auto image = [&](size_t i) { return images / (std::to_string(times[i]) + ".png"); };
  // Timestamps: drop frames 10..13 (a gap), add a malformed line, a duplicate.
  std::string stamps;
  for (size_t i = 0; i < times.size(); ++i) {
    if (i >= 10 && i <= 13) continue;
    stamps += std::to_string(times[i]) + " 1\n";
    if (i == 3) stamps += "garbage line\n";                   // line 5
    if (i == 5) stamps += std::to_string(times[i]) + " 1\n";  // line 8: duplicate
  }
  WriteText(root / "stereo.timestamps", stamps);
  fs::remove(image(2));  // listed but missing
  const std::string png = testing::ReadText(image(4));
  WriteText(image(4), png.substr(0, png.size() / 2));                        // truncated
  WriteText(image(6), "GIF89a not a png at all, padded to be long enough");  // not a PNG
  cv::imwrite(image(7).string(), cv::Mat(40, 32, CV_8UC1, cv::Scalar(9)));   // wrong size
  // VO: a chain break at line 6 and a NaN at line 9.
  std::string vo = "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw\n";
  for (size_t i = 1; i < times.size(); ++i) {
    const int64_t destination = i == 5 ? times[i - 1] - 7 : times[i - 1];
    vo += std::to_string(times[i]) + "," + std::to_string(destination) +
          (i == 8 ? ",nan,0,0,0,0,0\n" : ",0.3,0,0,0,0,0\n");
  }
  WriteText(root / "vo" / "vo.csv", vo);
  // INS: one malformed row (line 3).
  std::string ins = testing::ReadText(root / "gps" / "ins.csv");
  const size_t second_line = ins.find('\n', ins.find('\n') + 1) + 1;
  ins.insert(second_line, "1418381797950000,INS_SOLUTION_GOOD,not,a,row\n");
  WriteText(root / "gps" / "ins.csv", ins);
  // GPS: header only -> unusable file.
  WriteText(root / "gps" / "gps.csv", testing::kGpsHeader);
  // Models: LUT of the wrong length. Extrinsics dir without stereo.txt or ins.txt.
  WriteModels(dir.path() / "models", 32, 32);
  fs::create_directories(dir.path() / "extrinsics");

  InspectOptions options;
  options.traversal_dir = root;
  options.models_dir = dir.path() / "models";
  options.extrinsics_dir = dir.path() / "extrinsics";
  options.check_images = true;
  const TraversalReport report = InspectTraversal(options);
  const auto& p = report.problems;
  EXPECT_TRUE(report.ok());  // every fault is per-frame, per-row or per-file
  EXPECT_TRUE(HasProblem(p, root / "stereo.timestamps", 5, "two integers")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, root / "stereo.timestamps", 8, "duplicate")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, root / "stereo.timestamps", 0, "gap of 0.312 s")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, image(2), 0, "missing")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, image(4), 0, "truncated")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, image(6), 0, "not a PNG")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, image(7), 0, "32x40")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, root / "vo" / "vo.csv", 6, "chain break")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, root / "vo" / "vo.csv", 9, "'x'")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, dir.path() / "extrinsics" / "ins.txt", 0, "missing"))
      << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, root / "gps" / "ins.csv", 0, "not loaded")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, root / "gps" / "gps.csv", 0, "no valid GPS rows")) << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, dir.path() / "models" / "stereo_narrow_left_distortion_lut.bin", 0,
                         "64x48 images need"))
      << DumpProblems(p);
  EXPECT_TRUE(HasProblem(p, dir.path() / "extrinsics" / "stereo.txt", 0, "missing"))
      << DumpProblems(p);
  ASSERT_EQ(report.cameras.size(), 1u);
  const CameraReport& camera = report.cameras[0];
  EXPECT_EQ(camera.frames, 20u);
  ASSERT_EQ(camera.gaps.size(), 1u);
  EXPECT_EQ(camera.gaps[0].after, times[9]);
  EXPECT_EQ(camera.gaps[0].before, times[14]);
  EXPECT_EQ(camera.images_missing, 1u);
  EXPECT_EQ(camera.images_bad, 3u);
  EXPECT_FALSE(camera.model_ok);
  // The break planted at line 6, and the one the skipped NaN row leaves at line 10.
  EXPECT_EQ(report.vo.chain_breaks, 2u);
  EXPECT_TRUE(HasProblem(p, root / "vo" / "vo.csv", 10, "chain break")) << DumpProblems(p);
  EXPECT_FALSE(report.ins.loaded);
  EXPECT_TRUE(report.gps.present);
  EXPECT_FALSE(report.gps.loaded);
  // Frames strictly between a break row's previous source and its source:
  // none for the first break (consecutive frames), frame 8 for the second.
  EXPECT_EQ(camera.frames_in_vo_breaks, 1u);
  const std::string text = FormatTraversalReport(report);
  EXPECT_NE(text.find("chain breaks"), std::string::npos) << text;
  EXPECT_NE(text.find("warning: " + (root / "vo" / "vo.csv").string() + ":6:"), std::string::npos)
      << text;

  // The INS row fault is named once the extrinsics exist.
  WriteText(dir.path() / "extrinsics" / "ins.txt", "-1.7132 0.1181 1.1948 -0.0125 0.0400 0.0050\n");
  const TraversalReport second = InspectTraversal(options);
  EXPECT_TRUE(HasProblem(second.problems, root / "gps" / "ins.csv", 3, "expected 15"))
      << DumpProblems(second.problems);
  EXPECT_TRUE(second.ins.loaded);
}

TEST(Inspect, StructuralFailures) {
  testing::TempDir dir;
  InspectOptions options;
  options.traversal_dir = dir.path() / "absent";
  EXPECT_THROW(InspectTraversal(options), Error);
  options.traversal_dir = dir.path();  // exists, empty
  TraversalReport report = InspectTraversal(options);
  EXPECT_FALSE(report.ok());
  EXPECT_NE(FormatTraversalReport(report).find("no cameras found"), std::string::npos);
  options.camera = "stereo/middle";
  EXPECT_THROW(InspectTraversal(options), Error);
  options.camera.clear();
  options.models_dir = dir.path() / "no_models";
  EXPECT_THROW(InspectTraversal(options), Error);
  options.models_dir.clear();
  options.gap_factor = 0.5;
  EXPECT_THROW(InspectTraversal(options), Error);
  // Listed images that all are missing: structural.
  options.gap_factor = 1.5;
  WriteText(dir.path() / "stereo.timestamps", "1000 1\n2000 1\n");
  fs::create_directories(dir.path() / "stereo" / "centre");
  report = InspectTraversal(options);
  EXPECT_FALSE(report.ok());
  EXPECT_EQ(report.cameras.at(0).images_missing, 2u);
  options.camera = "mono_left";
  report = InspectTraversal(options);
  EXPECT_FALSE(report.ok());
}

TEST(BipmInfo, RunsOnATinyTraversal) {
  testing::TempDir dir;
  testing::TinyTraversalSpec spec;
  testing::WriteTinyTraversal(dir.path() / "t", spec);
  fs::remove(dir.path() / "t" / "stereo" / "centre" /
             (std::to_string(spec.start + spec.period) + ".png"));
  std::string output;
  const std::string exe = testing::BipmExecutable();
  ASSERT_EQ(testing::RunCommand(
                exe + " info " + (dir.path() / "t").string() + " --camera stereo/centre", &output),
            0)
      << output;
  EXPECT_NE(output.find("stereo/centre: 16 frames"), std::string::npos) << output;
  EXPECT_NE(output.find("VO: "), std::string::npos) << output;
  EXPECT_NE(output.find("but the image is missing"), std::string::npos) << output;
  EXPECT_NE(output.find("Result: usable, 1 warnings"), std::string::npos) << output;
  EXPECT_NE(testing::RunCommand(exe + " info " + dir.path().string(), &output), 0);
  EXPECT_NE(output.find("no cameras found"), std::string::npos) << output;
  EXPECT_NE(testing::RunCommand(exe + " info " + (dir.path() / "missing").string(), &output), 0);
  EXPECT_NE(output.find("does not exist"), std::string::npos) << output;
  EXPECT_EQ(testing::RunCommand(exe + " info --help", &output), 0);
  EXPECT_NE(output.find("Example"), std::string::npos) << output;
}

TEST(InspectOptions, EveryFieldDefinedOnceAndValidateNamesTheOption) {
  InspectOptions base;
  base.traversal_dir = "t";
  // The directories mutate to one that does not exist, which Validate refuses.
  testing::ExpectEveryFieldDefinedOnce(base, {{"camera", "stereo/left"}},
                                       {"models_dir", "extrinsics_dir"});
  InspectOptions o = base;
  o.camera = "stereo/centre/";  // a trailing slash names the same camera
  EXPECT_NO_THROW(o.Validate());
  o.camera = "stereo/middle";
  testing::ExpectError(o, "info: --camera: unknown camera 'stereo/middle'");
  o = base;
  o.gap_factor = 1.0;
  testing::ExpectError(o, "info: --gap-factor must be in (1, 1e+06], got 1");
  o = base;
  o.models_dir = "/nonexistent/models";
  testing::ExpectError(o, "info: --models-dir: directory /nonexistent/models does not exist");
  o = base;
  o.traversal_dir.clear();
  testing::ExpectError(o, "info: TRAVERSAL_DIR is required");
}

}  // namespace
}  // namespace bipm
