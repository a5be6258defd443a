#include "pipeline/eval.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "infer/torch_fixtures.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> ReadCsv(const fs::path& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(ReadFileToString(path));
  std::string line;
  while (std::getline(in, line)) rows.push_back(SplitString(line, ','));
  return rows;
}

int Column(const std::vector<std::string>& header, const std::string& name) {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  ADD_FAILURE() << "no column " << name;
  return 0;
}

size_t CountOccurrences(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t pos = text.find(what); pos != std::string::npos; pos = text.find(what, pos + 1)) ++n;
  return n;
}

// PSNR over the mask, computed independently of the evaluator.
double ReferencePsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  double sum = 0;
  int64_t n = 0;
  for (int r = 0; r < a.rows; ++r) {
    for (int c = 0; c < a.cols; ++c) {
      if (mask.at<uint8_t>(r, c) < 128) continue;
      for (int ch = 0; ch < 3; ++ch) {
        const double d = a.at<cv::Vec3b>(r, c)[ch] - b.at<cv::Vec3b>(r, c)[ch];
        sum += d * d;
        ++n;
      }
    }
  }
  return 10 * std::log10(255.0 * 255.0 / (sum / n));
}

TEST(Eval, TrainedGeneratorThroughBipmEval) {
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  testing::TempDir tmp;
  const fs::path out = tmp.path() / "eval";
  const fs::path dataset = dir / "dataset";
  std::string log;
  const std::string cmd = testing::BipmExecutable() + " eval --model " +
                          (dir / "trained.onnx").string() + " --dataset " + dataset.string() +
                          " --out " + out.string() + " --bands 4";
  ASSERT_EQ(testing::RunCommand(cmd, &log), 0) << log;

  // metrics.csv: a header and one row per test pair, every metric present.
  const auto metrics = ReadCsv(out / "metrics.csv");
  ASSERT_EQ(metrics.size(), 4u);
  const auto& header = metrics[0];
  for (const char* key :
       {"generated_vs_label.l1", "generated_vs_label.psnr", "generated_vs_label.ssim",
        "ipm_vs_label.psnr", "ipm_vs_gt.l1", "generated_vs_gt.ssim", "label_vs_gt.psnr",
        "generated.illumination_cv", "ipm.illumination_cv", "label.sharpness.band3"}) {
    Column(header, key);
  }
  for (size_t r = 1; r < metrics.size(); ++r) ASSERT_EQ(metrics[r].size(), header.size());
  // The PSNR of IPM vs label agrees with an independent computation.
  const std::string id = metrics[1][0];
  const cv::Mat ipm = cv::imread((dataset / "test_ipm" / (id + ".png")).string());
  const cv::Mat label = cv::imread((dataset / "test_B" / (id + ".png")).string());
  const cv::Mat mask =
      cv::imread((dataset / "test_mask" / (id + ".png")).string(), cv::IMREAD_GRAYSCALE);
  double psnr = 0;
  ASSERT_TRUE(ParseDouble(metrics[1][Column(header, "ipm_vs_label.psnr")], &psnr));
  EXPECT_NEAR(psnr, ReferencePsnr(ipm, label, mask), 1e-6);
  // SSIM of label vs itself would be 1; vs GT (0.95 gt + 6) it is close to 1.
  double ssim = 0;
  ASSERT_TRUE(ParseDouble(metrics[1][Column(header, "label_vs_gt.ssim")], &ssim));
  EXPECT_GT(ssim, 0.9);
  EXPECT_LE(ssim, 1.0);

  // bands.csv: one row per band, nearest first, contiguous distances.
  const auto bands = ReadCsv(out / "bands.csv");
  ASSERT_EQ(bands.size(), 5u);
  double near0 = 0, far3 = 0;
  ASSERT_TRUE(ParseDouble(bands[1][1], &near0));
  ASSERT_TRUE(ParseDouble(bands[4][2], &far3));
  EXPECT_NEAR(near0, 3.0, 1e-9);  // synthetic grid: x from 3 m to 19 m
  EXPECT_NEAR(far3, 19.0, 1e-9);
  const int label_recall = Column(bands[0], "label.marking_recall");
  const int label_precision = Column(bands[0], "label.marking_precision");
  Column(bands[0], "generated.sharpness");
  Column(bands[0], "ipm.marking_recall");
  Column(bands[0], "label.psnr");
  Column(bands[0], "ipm.psnr");
  const int generated_psnr = Column(bands[0], "generated.psnr");
  for (int b = 1; b <= 4; ++b) {
    double v = 0;
    ASSERT_TRUE(ParseDouble(bands[b][generated_psnr], &v)) << bands[b][generated_psnr];
  }
  // Per-band PSNR vs GT of pair 1 agrees with an independent computation
  // over the band's rows of the mask (band 0 = the bottom quarter).
  const cv::Mat gt = cv::imread((dataset / "test_gt" / (id + ".png")).string());
  const cv::Range band0(gt.rows - gt.rows / 4, gt.rows);
  ASSERT_TRUE(ParseDouble(metrics[1][Column(header, "ipm.psnr.band0")], &psnr));
  EXPECT_NEAR(psnr, ReferencePsnr(ipm.rowRange(band0), gt.rowRange(band0), mask.rowRange(band0)),
              1e-6);
  for (int b = 1; b <= 4; ++b) {
    double recall = 0, precision = 0;
    // The label is 0.95 * GT + 6: its paint (~229) must be found everywhere.
    ASSERT_TRUE(ParseDouble(bands[b][label_recall], &recall)) << bands[b][label_recall];
    ASSERT_TRUE(ParseDouble(bands[b][label_precision], &precision));
    EXPECT_GT(recall, 0.7) << "band " << b;
    EXPECT_GT(precision, 0.9) << "band " << b;
  }

  // summary.json and the paired images.
  const std::string summary = ReadFileToString(out / "summary.json");
  for (const char* key : {"\"images_per_second\"", "\"share_outside_network\"", "\"aggregate\"",
                          "\"generated_vs_gt.psnr\"", "\"pipeline_tokens\"", "\"has_gt\": true"}) {
    EXPECT_NE(summary.find(key), std::string::npos) << key;
  }
  const cv::Mat paired = cv::imread((out / "pairs" / (id + ".png")).string());
  ASSERT_FALSE(paired.empty());
  EXPECT_EQ(paired.rows, 64);
  EXPECT_EQ(paired.cols, 64 + 4 * 32 + 4 * 2);  // front | ipm | generated | label | gt
  EXPECT_TRUE(fs::exists(out / "generated" / (id + ".png")));

  // report.html: self-contained, one inline image per pair, SVG charts.
  const std::string html = ReadFileToString(out / "report.html");
  EXPECT_EQ(CountOccurrences(html, "data:image/png;base64,"), 3u);
  // sharpness, PSNR vs GT (with GT), marking recall and precision (with GT markings)
  EXPECT_EQ(CountOccurrences(html, "<svg"), 4u);
  EXPECT_NE(html.find("PSNR vs GT"), std::string::npos);
  EXPECT_EQ(html.find("src='http"), std::string::npos);
  EXPECT_EQ(html.find("src='file"), std::string::npos);

  // Same numbers whatever the thread count.
  const fs::path out1 = tmp.path() / "eval1";
  ASSERT_EQ(testing::RunCommand(testing::BipmExecutable() + " --threads 1 eval --model " +
                                    (dir / "trained.onnx").string() + " --dataset " +
                                    dataset.string() + " --out " + out1.string() + " --bands 4",
                                &log),
            0)
      << log;
  EXPECT_EQ(ReadFileToString(out1 / "metrics.csv"), ReadFileToString(out / "metrics.csv"));
  EXPECT_EQ(ReadFileToString(out1 / "bands.csv"), ReadFileToString(out / "bands.csv"));
}

TEST(Eval, ReportRendersInHeadlessChromium) {
  std::string which;
  if (testing::RunCommand("command -v chromium || command -v chromium-browser", &which) != 0) {
    GTEST_SKIP() << "chromium not installed (apt package chromium): browser check of "
                    "report.html skipped";
  }
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  testing::TempDir tmp;
  const fs::path out = tmp.path() / "eval";
  std::string log;
  ASSERT_EQ(testing::RunCommand(testing::BipmExecutable() + " eval --model " +
                                    (dir / "trained.onnx").string() + " --dataset " +
                                    (dir / "dataset").string() + " --out " + out.string(),
                                &log),
            0)
      << log;
  const std::string browser = Trim(which.substr(0, which.find('\n')));
  const fs::path shot = tmp.path() / "report.png";
  std::string dom;
  const std::string flags = " --headless --no-sandbox --disable-gpu --window-size=1200,1600 ";
  ASSERT_EQ(testing::RunCommand(browser + flags + "--screenshot=" + shot.string() + " file://" +
                                    (out / "report.html").string(),
                                &log),
            0)
      << log;
  ASSERT_TRUE(fs::exists(shot));
  EXPECT_GT(fs::file_size(shot), 1000u);
  const cv::Mat png = cv::imread(shot.string());
  EXPECT_FALSE(png.empty());
  ASSERT_EQ(testing::RunCommand(browser + flags + "--virtual-time-budget=3000 --dump-dom file://" +
                                    (out / "report.html").string() + " 2>/dev/null",
                                &dom),
            0);
  EXPECT_NE(dom.find("data-images=\"3\""), std::string::npos) << dom.substr(0, 400);
  EXPECT_NE(dom.find("data-broken-images=\"0\""), std::string::npos) << dom.substr(0, 400);
}

TEST(Eval, BrokenPairIsSkippedAndMaxPairsHonoured) {
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  testing::TempDir tmp;
  const fs::path dataset = tmp.path() / "dataset";
  fs::copy(dir / "dataset", dataset, fs::copy_options::recursive);
  WriteFileAtomic(dataset / "test_B" / "000001.png", std::string("not a png"));
  EvalOptions o;
  o.model = dir / "trained.onnx";
  o.dataset = dataset;
  o.out = tmp.path() / "out";
  const EvalSummary s = RunEval(o);
  EXPECT_EQ(s.pairs, 2);
  EXPECT_TRUE(s.has_gt);
  EXPECT_GT(s.images_per_second, 0);
  EXPECT_FALSE(fs::exists(o.out / "pairs" / "000001.png"));
  EXPECT_TRUE(fs::exists(o.out / "pairs" / "000002.png"));
  EXPECT_NE(ReadFileToString(o.out / "summary.json").find("\"skipped\": 1"), std::string::npos);
  ASSERT_EQ(s.per_band.at("generated.sharpness").size(), 4u);
  EXPECT_NEAR(s.band_near_m.front(), 3.0, 1e-9);
  EXPECT_GT(s.aggregate.at("label_vs_gt.psnr"), s.aggregate.at("generated_vs_gt.psnr"));

  o.max_pairs = 1;
  o.bands = 2;
  o.out = tmp.path() / "out1";
  const EvalSummary one = RunEval(o);
  EXPECT_EQ(one.pairs, 1);
  EXPECT_EQ(one.per_band.at("ipm.marking_recall").size(), 2u);
}

// Lines of a text file, without those holding timings (they differ between
// any two runs, sharded or not).
std::string WithoutTimings(const std::string& text) {
  std::string out;
  for (const std::string& line : SplitString(text, '\n')) {
    if (line.find("timing") != std::string::npos || line.find("images/s") != std::string::npos)
      continue;
    out += line + "\n";
  }
  return out;
}

TEST(Eval, ShardsMergedGiveTheUnshardedOutputs) {
  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  testing::TempDir tmp;
  const std::string base = testing::BipmExecutable() + " eval --model " +
                           (dir / "trained.onnx").string() + " --dataset " +
                           (dir / "dataset").string() + " --report-images 2 --out ";
  const fs::path single = tmp.path() / "single", sharded = tmp.path() / "sharded";
  std::string log;
  ASSERT_EQ(testing::RunCommand(base + single.string(), &log), 0) << log;
  ASSERT_EQ(testing::RunCommand(base + sharded.string() + " --shard 1/2", &log), 0) << log;
  EXPECT_FALSE(fs::exists(sharded / "metrics.csv"));
  const std::string merge = testing::BipmExecutable() + " merge " + sharded.string();
  EXPECT_EQ(testing::RunCommand(merge, &log), 3) << log;
  EXPECT_NE(log.find("resubmit shards 0 of 2"), std::string::npos) << log;
  ASSERT_EQ(testing::RunCommand(base + sharded.string() + " --shard 0/2", &log), 0) << log;
  ASSERT_EQ(testing::RunCommand(merge, &log), 0) << log;
  EXPECT_NE(log.find("merge: eval, 2 shards, 3 items complete"), std::string::npos) << log;
  for (const char* file : {"metrics.csv", "bands.csv"}) {
    EXPECT_EQ(ReadFileToString(single / file), ReadFileToString(sharded / file)) << file;
  }
  for (const char* file : {"summary.json", "report.html"}) {
    EXPECT_EQ(WithoutTimings(ReadFileToString(single / file)),
              WithoutTimings(ReadFileToString(sharded / file)))
        << file;
  }
  for (const char* folder : {"generated", "pairs"}) {
    for (const auto& entry : fs::directory_iterator(single / folder)) {
      const fs::path other = sharded / folder / entry.path().filename();
      ASSERT_TRUE(fs::exists(other)) << other;
      EXPECT_EQ(ReadFileToString(entry.path()), ReadFileToString(other)) << other;
    }
  }
  EXPECT_FALSE(fs::exists(sharded / ".shards"));
}

TEST(Eval, OptionsAndMismatchedDatasetsAreRefused) {
  EvalOptions o;
  EXPECT_THROW(o.Validate(), Error);
  o.model = "m.onnx";
  o.dataset = "d";
  o.out = "o";
  EXPECT_NO_THROW(o.Validate());
  o.bands = 0;
  EXPECT_THROW(o.Validate(), Error);
  o.bands = 4;
  o.split = "../x";
  EXPECT_THROW(o.Validate(), Error);

  BIPM_REQUIRE_TORCH_FIXTURES(dir);
  testing::TempDir tmp;
  // A dataset whose BEV size differs from the model's.
  std::string yaml = ReadFileToString(dir / "dataset" / "dataset.yaml");
  const size_t pos = yaml.find("rows: 64");
  ASSERT_NE(pos, std::string::npos);
  yaml.replace(pos, 8, "rows: 80");
  WriteFileAtomic(tmp.path() / "dataset.yaml", yaml);
  o.model = dir / "trained.onnx";
  o.dataset = tmp.path();
  o.out = tmp.path() / "out";
  EXPECT_THROW(RunEval(o), Error);
}

}  // namespace
}  // namespace bipm
