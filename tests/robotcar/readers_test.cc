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

// A hand-made mosaic of one known colour must demosaic back to that colour in
// BGR order; demosaicing it as any other pattern must not.
TEST(Bayer, HandMadeMosaicGivesItsColourInBgrOrder) {
  const cv::Vec3b colour(30, 100, 200);  // B, G, R
  const std::vector<std::pair<std::string, BayerPattern>> patterns = {
      {"GBRG", BayerPattern::kGBRG},
      {"RGGB", BayerPattern::kRGGB},
      {"BGGR", BayerPattern::kBGGR},
      {"GRBG", BayerPattern::kGRBG}};
  for (const auto& [name, pattern] : patterns) {
    const cv::Mat mosaic = testing::MakeMosaic(16, 12, name, colour);
    for (const auto& [other_name, other] : patterns) {
      const cv::Mat bgr = DemosaicBayer(mosaic, other);
      ASSERT_EQ(bgr.type(), CV_8UC3);
      ASSERT_EQ(bgr.size(), mosaic.size());
      const cv::Vec3b centre = bgr.at<cv::Vec3b>(6, 8);
      if (other == pattern) {
        for (int r = 2; r < 10; ++r) {
          for (int c = 2; c < 14; ++c) {
            EXPECT_EQ(bgr.at<cv::Vec3b>(r, c), colour) << name << " at " << r << "," << c;
          }
        }
      } else {
        EXPECT_NE(centre, colour) << "mosaic " << name << " demosaiced as " << other_name;
      }
    }
  }
}

TEST(Bayer, RedAndBlueHalvesStayOnTheirSides) {
  // Left half pure red, right half pure blue, as GBRG (stereo) and RGGB (mono).
  for (const auto& [name, pattern] : std::vector<std::pair<std::string, BayerPattern>>{
           {"GBRG", BayerPattern::kGBRG}, {"RGGB", BayerPattern::kRGGB}}) {
    cv::Mat left = testing::MakeMosaic(16, 8, name, cv::Vec3b(0, 0, 255));
    cv::Mat right = testing::MakeMosaic(16, 8, name, cv::Vec3b(255, 0, 0));
    cv::Mat mosaic = left.clone();
    right(cv::Rect(8, 0, 8, 8)).copyTo(mosaic(cv::Rect(8, 0, 8, 8)));
    const cv::Mat bgr = DemosaicBayer(mosaic, pattern);
    EXPECT_EQ(bgr.at<cv::Vec3b>(4, 3), cv::Vec3b(0, 0, 255)) << name;
    EXPECT_EQ(bgr.at<cv::Vec3b>(4, 12), cv::Vec3b(255, 0, 0)) << name;
  }
}

const std::vector<DemosaicMethod> kMethods = {DemosaicMethod::kBilinear, DemosaicMethod::kVng,
                                              DemosaicMethod::kEdgeAware, DemosaicMethod::kMalvar};
const std::vector<BayerPattern> kPatterns = {BayerPattern::kGBRG, BayerPattern::kRGGB,
                                             BayerPattern::kBGGR, BayerPattern::kGRBG};

TEST(Demosaic, MethodNamesRoundTripAndUnknownNamesAreErrors) {
  for (const DemosaicMethod m : kMethods) EXPECT_EQ(ParseDemosaicMethod(DemosaicMethodName(m)), m);
  EXPECT_EQ(ParseDemosaicMethod("EA"), DemosaicMethod::kEdgeAware);
  EXPECT_EQ(ParseDemosaicMethod("Malvar"), DemosaicMethod::kMalvar);
  try {
    ParseDemosaicMethod("ahd");
    FAIL() << "unknown method accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'ahd'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bilinear, vng, edge-aware or malvar"), std::string::npos)
        << e.what();
  }
}

// A smooth colour image (B, G and R vary differently), mosaiced as `pattern`.
cv::Mat SmoothColourImage(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c) {
      const double x = c / static_cast<double>(width), y = r / static_cast<double>(height);
      image.at<cv::Vec3b>(r, c) = cv::Vec3b(
          cv::saturate_cast<uint8_t>(40 + 150 * x), cv::saturate_cast<uint8_t>(60 + 120 * y),
          cv::saturate_cast<uint8_t>(200 - 90 * (x + y) + 12 * std::sin(9 * x)));
    }
  return image;
}

cv::Mat Mosaic(const cv::Mat& bgr, BayerPattern pattern) {
  const std::string name = BayerPatternName(pattern);
  cv::Mat mosaic(bgr.size(), CV_8UC1);
  for (int r = 0; r < bgr.rows; ++r)
    for (int c = 0; c < bgr.cols; ++c) {
      const char colour = name[(r % 2) * 2 + (c % 2)];
      mosaic.at<uint8_t>(r, c) = bgr.at<cv::Vec3b>(r, c)[colour == 'B' ? 0 : colour == 'G' ? 1 : 2];
    }
  return mosaic;
}

double InteriorPsnr(const cv::Mat& a, const cv::Mat& b, int margin) {
  const cv::Rect inner(margin, margin, a.cols - 2 * margin, a.rows - 2 * margin);
  return cv::PSNR(a(inner), b(inner));
}

// Every method puts every colour where the pattern says: demosaicing the
// mosaic of a smooth image gives the image back (a wrong phase swaps or
// garbles the colours, far below the threshold), for every pattern.
TEST(Demosaic, EveryMethodPlacesTheColoursOfEveryPattern) {
  const cv::Mat truth = SmoothColourImage(80, 64);
  for (const BayerPattern pattern : kPatterns) {
    const cv::Mat mosaic = Mosaic(truth, pattern);
    for (const DemosaicMethod method : kMethods) {
      const std::string what = BayerPatternName(pattern) + " " + DemosaicMethodName(method);
      const cv::Mat bgr = DemosaicBayer(mosaic, pattern, method);
      ASSERT_EQ(bgr.type(), CV_8UC3) << what;
      ASSERT_EQ(bgr.size(), mosaic.size()) << what;
      EXPECT_GT(InteriorPsnr(bgr, truth, 4), 38.0) << what;
      for (const BayerPattern other : kPatterns) {
        if (other == pattern) continue;
        EXPECT_LT(InteriorPsnr(DemosaicBayer(mosaic, other, method), truth, 4), 20.0)
            << what << " demosaiced as " << BayerPatternName(other);
      }
      // A constant colour comes back exactly, borders included.
      const cv::Vec3b colour(30, 100, 200);
      const cv::Mat flat = DemosaicBayer(
          testing::MakeMosaic(16, 12, BayerPatternName(pattern), colour), pattern, method);
      for (int r = 0; r < flat.rows; ++r)
        for (int c = 0; c < flat.cols; ++c)
          ASSERT_EQ(flat.at<cv::Vec3b>(r, c), colour) << what << " at " << r << "," << c;
    }
  }
}

// No method moves the image: the centroid of a bright square on grey stays
// put (OpenCV 4.6's VNG alone would move it two rows up; DemosaicBayer undoes that).
TEST(Demosaic, NoMethodShiftsTheImage) {
  cv::Mat scene(48, 64, CV_8UC1, cv::Scalar(50));
  scene(cv::Rect(21, 17, 13, 11)).setTo(210);
  const auto centroid = [](const cv::Mat& grey) {
    const cv::Moments m = cv::moments(grey - 50);
    return cv::Point2d(m.m10 / m.m00, m.m01 / m.m00);
  };
  const cv::Point2d expected = centroid(scene);
  for (const BayerPattern pattern : kPatterns)
    for (const DemosaicMethod method : kMethods) {
      // A grey scene's mosaic is the scene itself, whatever the pattern.
      const cv::Mat bgr = DemosaicBayer(scene, pattern, method);
      cv::Mat grey;
      cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
      const cv::Point2d got = centroid(grey);
      EXPECT_NEAR(got.x, expected.x, 0.25) << DemosaicMethodName(method);
      EXPECT_NEAR(got.y, expected.y, 0.25) << DemosaicMethodName(method);
    }
}

// Malvar-He-Cutler against the paper's formulas written out pixel by pixel
// (in the interior, where no border rule applies), for every pattern.
TEST(Demosaic, MalvarMatchesThePapersFormulas) {
  cv::Mat mosaic(20, 24, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(mosaic, cv::RNG::UNIFORM, 0, 256);
  const auto at = [&](int r, int c) { return static_cast<double>(mosaic.at<uint8_t>(r, c)); };
  for (const BayerPattern pattern : kPatterns) {
    const std::string name = BayerPatternName(pattern);
    const cv::Mat bgr = DemosaicBayer(mosaic, pattern, DemosaicMethod::kMalvar);
    for (int r = 2; r < mosaic.rows - 2; ++r)
      for (int c = 2; c < mosaic.cols - 2; ++c) {
        const char own = name[(r % 2) * 2 + (c % 2)];
        const char beside = name[(r % 2) * 2 + 1 - (c % 2)];  // colour of the row neighbours
        const double x = at(r, c);
        const double cross1 = at(r - 1, c) + at(r + 1, c) + at(r, c - 1) + at(r, c + 1);
        const double cross2 = at(r - 2, c) + at(r + 2, c) + at(r, c - 2) + at(r, c + 2);
        const double diag =
            at(r - 1, c - 1) + at(r - 1, c + 1) + at(r + 1, c - 1) + at(r + 1, c + 1);
        const double row1 = at(r, c - 1) + at(r, c + 1), col1 = at(r - 1, c) + at(r + 1, c);
        const double row2 = at(r, c - 2) + at(r, c + 2), col2 = at(r - 2, c) + at(r + 2, c);
        double b = 0, g = 0, red = 0;
        if (own == 'G') {
          g = x;
          const double along_row = (5 * x + 4 * row1 - diag - row2 + 0.5 * col2) / 8;
          const double along_col = (5 * x + 4 * col1 - diag - col2 + 0.5 * row2) / 8;
          (beside == 'R' ? red : b) = along_row;
          (beside == 'R' ? b : red) = along_col;
        } else {
          g = (4 * x + 2 * cross1 - cross2) / 8;
          const double other = (6 * x + 2 * diag - 1.5 * cross2) / 8;
          (own == 'R' ? red : b) = x;
          (own == 'R' ? b : red) = other;
        }
        const cv::Vec3b expected(cv::saturate_cast<uint8_t>(b), cv::saturate_cast<uint8_t>(g),
                                 cv::saturate_cast<uint8_t>(red));
        const cv::Vec3b got = bgr.at<cv::Vec3b>(r, c);
        for (int k = 0; k < 3; ++k)
          ASSERT_LE(std::abs(got[k] - expected[k]), 1) << name << " at " << r << "," << c;
      }
  }
}

TEST(Png, MatEncoderRoundTripsOpenCvTypesAndRefusesOthers) {
  testing::TempDir dir;
  cv::Mat mosaic(6, 10, CV_8UC1), colour(6, 10, CV_8UC3), wide(6, 10, CV_16UC1);
  cv::randu(mosaic, 0, 256);
  cv::randu(colour, 0, 256);
  cv::randu(wide, 0, 65536);
  WritePngAtomic(dir.path() / "m.png", mosaic);
  EXPECT_EQ(cv::norm(LoadBayerMosaic(dir.path() / "m.png", 10, 6), mosaic, cv::NORM_INF), 0);
  for (const cv::Mat& image : {colour, wide}) {
    EXPECT_EQ(cv::norm(cv::imdecode(EncodePng(image), cv::IMREAD_UNCHANGED), image, cv::NORM_INF),
              0);
  }
  EXPECT_THROW(EncodePng(cv::Mat(4, 4, CV_32FC1, cv::Scalar(0))), Error);
  EXPECT_THROW(EncodePng(cv::Mat()), Error);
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
