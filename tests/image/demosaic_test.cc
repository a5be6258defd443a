// Bayer patterns and demosaicing (lib/image/bayer.h).
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "image/bayer.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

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

}  // namespace
}  // namespace bipm
