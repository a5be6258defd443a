// Timestamps, Bayer images and extrinsics.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "robotcar/extrinsics.h"
#include "robotcar/image.h"
#include "robotcar/timestamps.h"
#include "robotcar/tiny_traversal.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::DumpProblems;
using testing::HasProblem;

namespace fs = std::filesystem;
using testing::ThrowsInputError;
using testing::WriteText;

// ---------------------------------------------------------------- timestamps

TEST(Timestamps, ReadsEntriesAndChunks) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "stereo.timestamps";
  WriteText(file, "1418381798076682 1\n1418381798139173 1\r\n\n1418381798201664 2\n");
  std::vector<Problem> problems;
  const auto entries = ReadTimestampsFile(file, &problems);
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(entries[0].timestamp, 1418381798076682);
  EXPECT_EQ(entries[1].timestamp, 1418381798139173);
  EXPECT_EQ(entries[2].chunk, 2);
  EXPECT_TRUE(problems.empty()) << DumpProblems(problems);
}

TEST(Timestamps, BadLinesAreProblemsWithFileAndLine) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "mono_left.timestamps";
  WriteText(file,
            "1000 1\n"        // 1 ok
            "2000 x\n"        // 2 bad chunk
            "3000\n"          // 3 one field
            "2000 1\n"        // 4 ok (2000 > 1000)
            "2000 1\n"        // 5 duplicate
            "1500 1\n"        // 6 backwards
            "nan 1\n"         // 7 not an integer
            "-5 1\n"          // 8 negative
            "4000 1 extra\n"  // 9 three fields
            "5000 1\n");      // 10 ok
  std::vector<Problem> problems;
  const auto entries = ReadTimestampsFile(file, &problems);
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(entries[0].timestamp, 1000);
  EXPECT_EQ(entries[1].timestamp, 2000);
  EXPECT_EQ(entries[2].timestamp, 5000);
  const std::string f = file.string();
  EXPECT_TRUE(HasProblem(problems, f, 2, "two integers")) << DumpProblems(problems);
  EXPECT_TRUE(HasProblem(problems, f, 3, "two integers")) << DumpProblems(problems);
  EXPECT_TRUE(HasProblem(problems, f, 5, "duplicate")) << DumpProblems(problems);
  EXPECT_TRUE(HasProblem(problems, f, 6, "not monotonic")) << DumpProblems(problems);
  EXPECT_TRUE(HasProblem(problems, f, 7, "two integers")) << DumpProblems(problems);
  EXPECT_TRUE(HasProblem(problems, f, 8, "implausible")) << DumpProblems(problems);
  EXPECT_TRUE(HasProblem(problems, f, 9, "two integers")) << DumpProblems(problems);
  EXPECT_EQ(problems.size(), 7u) << DumpProblems(problems);
}

TEST(Timestamps, MissingEmptyAndBinaryFilesThrow) {
  testing::TempDir dir;
  const fs::path missing = dir.path() / "nope.timestamps";
  EXPECT_TRUE(ThrowsInputError([&] { ReadTimestampsFile(missing, nullptr); },
                               {missing.string(), "missing"}));
  const fs::path empty = dir.path() / "empty.timestamps";
  WriteText(empty, "");
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadTimestampsFile(empty, nullptr); }, {empty.string(), "no valid"}));
  // A long binary line must not be kept whole; every line is junk.
  const fs::path binary = dir.path() / "binary.timestamps";
  WriteText(binary, std::string(100000, '\x01') + "\n\x02\x03\n");
  std::vector<Problem> problems;
  EXPECT_TRUE(ThrowsInputError([&] { ReadTimestampsFile(binary, &problems); }, {"no valid"}));
  EXPECT_TRUE(HasProblem(problems, binary.string(), 1, "too long")) << DumpProblems(problems);
  EXPECT_TRUE(ThrowsInputError([&] { ReadTimestampsFile(dir.path(), nullptr); }, {"directory"}));
}

// ---------------------------------------------------------------- images

TEST(Bayer, DefaultPatternsAndNames) {
  EXPECT_EQ(DefaultBayerPattern("stereo/centre"), BayerPattern::kGBRG);
  EXPECT_EQ(DefaultBayerPattern("stereo/left/"), BayerPattern::kGBRG);
  EXPECT_EQ(DefaultBayerPattern("mono_rear"), BayerPattern::kRGGB);
  EXPECT_THROW(DefaultBayerPattern("lms_front"), Error);
  EXPECT_EQ(ParseBayerPattern("rggb"), BayerPattern::kRGGB);
  EXPECT_EQ(ParseBayerPattern("GRBG"), BayerPattern::kGRBG);
  EXPECT_THROW(ParseBayerPattern("RGB"), Error);
  for (auto p :
       {BayerPattern::kGBRG, BayerPattern::kRGGB, BayerPattern::kBGGR, BayerPattern::kGRBG}) {
    EXPECT_EQ(ParseBayerPattern(BayerPatternName(p)), p);
  }
}

TEST(Bayer, LoadsPngAndChecksSize) {
  testing::TempDir dir;
  const fs::path png = dir.path() / "1000.png";
  const cv::Vec3b colour(10, 150, 240);
  ASSERT_TRUE(cv::imwrite(png.string(), testing::MakeMosaic(64, 48, "RGGB", colour)));
  const cv::Mat bgr = LoadBayerImage(png, BayerPattern::kRGGB);
  ASSERT_EQ(bgr.cols, 64);
  ASSERT_EQ(bgr.rows, 48);
  EXPECT_EQ(bgr.at<cv::Vec3b>(20, 30), colour);
  const PngHeader header = ReadPngHeader(png);
  EXPECT_EQ(header.width, 64);
  EXPECT_EQ(header.height, 48);
  EXPECT_EQ(header.bit_depth, 8);
  EXPECT_EQ(header.color_type, 0);
  EXPECT_NO_THROW(LoadBayerImage(png, BayerPattern::kRGGB, 64, 48));
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(png, BayerPattern::kRGGB, 1280, 960); },
                               {png.string(), "64x48", "1280x960"}));
}

std::string PngBytesWithHeader(uint32_t width, uint32_t height) {
  std::string bytes = "\x89PNG\r\n\x1a\n";
  bytes += std::string("\0\0\0\x0d", 4) + "IHDR";
  for (uint32_t v : {width, height}) {
    for (int shift = 24; shift >= 0; shift -= 8)
      bytes.push_back(static_cast<char>((v >> shift) & 0xff));
  }
  bytes += std::string("\x08\x00\x00\x00\x00", 5);  // 8-bit grey
  bytes += std::string("\0\0\0\0", 4);              // CRC (never checked: refused before)
  bytes += std::string(64, '\0');
  return bytes;
}

TEST(Bayer, BadFilesThrowNamingTheFile) {
  testing::TempDir dir;
  const fs::path missing = dir.path() / "missing.png";
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(missing, BayerPattern::kGBRG); },
                               {missing.string(), "missing"}));
  const fs::path text = dir.path() / "text.png";
  WriteText(text, "this is not a png image, just some text to fill the header bytes");
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(text, BayerPattern::kGBRG); },
                               {text.string(), "not a PNG"}));
  const fs::path tiny = dir.path() / "tiny.png";
  WriteText(tiny, "\x89PNG");
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(tiny, BayerPattern::kGBRG); },
                               {tiny.string(), "not a PNG"}));
  // A header claiming 100000x100000 is refused before any decoding.
  const fs::path huge = dir.path() / "huge.png";
  WriteText(huge, PngBytesWithHeader(100000, 100000));
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(huge, BayerPattern::kGBRG); },
                               {huge.string(), "100000x100000", "refusing"}));
  EXPECT_TRUE(ThrowsInputError([&] { ReadPngHeader(huge); }, {huge.string(), "refusing"}));
  const fs::path zero = dir.path() / "zero.png";
  WriteText(zero, PngBytesWithHeader(0, 48));
  EXPECT_TRUE(
      ThrowsInputError([&] { LoadBayerImage(zero, BayerPattern::kGBRG); }, {zero.string()}));
  // Truncated: the first half of a valid PNG of noise (so it does not compress to nothing).
  cv::Mat noise(48, 64, CV_8UC1);
  cv::randu(noise, 0, 255);
  const fs::path good = dir.path() / "good.png";
  ASSERT_TRUE(cv::imwrite(good.string(), noise));
  const std::string bytes = testing::ReadText(good);
  const fs::path truncated = dir.path() / "truncated.png";
  WriteText(truncated, bytes.substr(0, bytes.size() / 2));
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(truncated, BayerPattern::kGBRG); },
                               {truncated.string(), "truncated or corrupt"}));
  // 16-bit and colour PNGs are not RobotCar Bayer images.
  const fs::path deep = dir.path() / "deep.png";
  ASSERT_TRUE(cv::imwrite(deep.string(), cv::Mat(48, 64, CV_16UC1, cv::Scalar(1000))));
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(deep, BayerPattern::kGBRG); },
                               {deep.string(), "bit depth 16"}));
  const fs::path colour = dir.path() / "colour.png";
  ASSERT_TRUE(cv::imwrite(colour.string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(colour, BayerPattern::kGBRG); },
                               {colour.string(), "colour type 2"}));
  EXPECT_TRUE(ThrowsInputError([&] { LoadBayerImage(dir.path(), BayerPattern::kGBRG); },
                               {"not a regular file"}));
}

// ---------------------------------------------------------------- extrinsics

Eigen::Matrix3d IndependentRzRyRx(double roll, double pitch, double yaw) {
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch),
               cy = std::cos(yaw), sy = std::sin(yaw);
  Eigen::Matrix3d rx, ry, rz;
  rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
  ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
  rz << cy, -sy, 0, sy, cy, 0, 0, 0, 1;
  return rz * ry * rx;
}

TEST(Extrinsics, EveryRealSdkFile) {
  const auto sdk = testing::SdkReferenceDir();
  if (!sdk) GTEST_SKIP() << "../shared/robotcar-sdk-reference not present";
  int files = 0;
  for (const auto& entry : fs::directory_iterator(*sdk / "extrinsics")) {
    if (entry.path().extension() != ".txt") continue;
    ++files;
    std::istringstream in(testing::ReadText(entry.path()));
    std::array<double, 6> expected{};
    for (double& v : expected) ASSERT_TRUE(in >> v) << entry.path();
    const auto values = ReadExtrinsicsXyzRpy(entry.path());
    for (int i = 0; i < 6; ++i) EXPECT_DOUBLE_EQ(values[i], expected[i]) << entry.path();
    Eigen::Matrix4d sdk_matrix = Eigen::Matrix4d::Identity();
    sdk_matrix.block<3, 3>(0, 0) = IndependentRzRyRx(expected[3], expected[4], expected[5]);
    sdk_matrix.block<3, 1>(0, 3) = Eigen::Vector3d(expected[0], expected[1], expected[2]);
    const std::string sensor = entry.path().stem().string();
    const Pose vehicle_from_sensor = ReadExtrinsics(entry.path());
    const Eigen::Matrix4d expected_matrix =
        ExtrinsicsAreCameraFromVehicle(sensor) ? Eigen::Matrix4d(sdk_matrix.inverse()) : sdk_matrix;
    EXPECT_LT((vehicle_from_sensor.matrix() - expected_matrix).norm(), 1e-12) << sensor;
    // Every sensor sits on the car: within 1 m of the centre line, 3 m along it.
    const Eigen::Vector3d position = vehicle_from_sensor.translation();
    EXPECT_LT(std::abs(position.y()), 1.0) << sensor << " at " << position.transpose();
    EXPECT_LT(std::abs(position.x()), 3.0) << sensor;
  }
  EXPECT_GE(files, 11);
}

TEST(Extrinsics, RealCamerasLookWhereTheirNamesSay) {
  const auto sdk = testing::SdkReferenceDir();
  if (!sdk) GTEST_SKIP() << "../shared/robotcar-sdk-reference not present";
  const auto look = [&](const std::string& name) {
    // The camera frame's x axis is its optical axis.
    return Eigen::Vector3d(ReadExtrinsics(*sdk / "extrinsics" / (name + ".txt")).linear().col(0));
  };
  const auto position = [&](const std::string& name) {
    return Eigen::Vector3d(ReadExtrinsics(*sdk / "extrinsics" / (name + ".txt")).translation());
  };
  EXPECT_LT(look("mono_left").y(), -0.8);  // y is right: left means negative y
  EXPECT_LT(position("mono_left").y(), 0.0);
  EXPECT_GT(look("mono_right").y(), 0.8);
  EXPECT_GT(position("mono_right").y(), 0.0);
  EXPECT_LT(look("mono_rear").x(), -0.9);
  EXPECT_LT(position("mono_rear").x(), -1.5);
  EXPECT_GT(position("lms_front").x(), 1.0);  // the front laser is ahead of the camera
  EXPECT_GT(position("ins").z(), 0.5);        // the INS sits below the roof camera
  EXPECT_LT(position("velodyne_left").y(), 0.0);
  EXPECT_GT(position("velodyne_right").y(), 0.0);
  EXPECT_TRUE(ReadExtrinsics(*sdk / "extrinsics" / "stereo.txt").isApprox(Pose::Identity()));
}

TEST(Extrinsics, CameraDirToFile) {
  EXPECT_EQ(ExtrinsicsFileForCamera("stereo/centre"), "stereo.txt");
  EXPECT_EQ(ExtrinsicsFileForCamera("stereo/right"), "stereo.txt");
  EXPECT_EQ(ExtrinsicsFileForCamera("mono_rear"), "mono_rear.txt");
  EXPECT_THROW(ExtrinsicsFileForCamera("radar"), Error);
}

TEST(Extrinsics, BadFilesThrowNamingFileAndLine) {
  testing::TempDir dir;
  const fs::path missing = dir.path() / "ins.txt";
  EXPECT_TRUE(ThrowsInputError([&] { ReadExtrinsics(missing); }, {missing.string(), "missing"}));
  const fs::path five = dir.path() / "five.txt";
  WriteText(five, "1 2 3 4 5\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadExtrinsics(five); }, {five.string(), "got 5"}));
  const fs::path seven = dir.path() / "seven.txt";
  WriteText(seven, "1 2 3\n4 5 6 7\n");
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadExtrinsics(seven); }, {seven.string() + ":2:", "more than six"}));
  const fs::path nan = dir.path() / "nan.txt";
  WriteText(nan, "\n1 2 nan 4 5 6\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadExtrinsics(nan); }, {nan.string() + ":2:", "'nan'"}));
  const fs::path inf = dir.path() / "inf.txt";
  WriteText(inf, "1 2 3 4 5 inf");
  EXPECT_TRUE(ThrowsInputError([&] { ReadExtrinsics(inf); }, {inf.string() + ":1:", "'inf'"}));
  const fs::path empty = dir.path() / "empty.txt";
  WriteText(empty, "");
  EXPECT_TRUE(ThrowsInputError([&] { ReadExtrinsics(empty); }, {empty.string(), "got 0"}));
}

}  // namespace
}  // namespace bipm
