#include "dataset/manifest_check.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/files.h"
#include "testing/option_fields_testing.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::WriteText;

using testing::TempDir;

constexpr int64_t kStart = 1418381415000000;
constexpr int64_t kPeriod = 62500;  // 16 Hz
constexpr int kFrames = 40;
constexpr int kStillFrames = 10;  // the vehicle waits at first, then drives
constexpr double kStep = 0.2;     // metres per frame once moving

int64_t FrameTime(int k) { return kStart + k * kPeriod; }
// Forward position of frame k along the (straight) drive.
double Position(int k) { return k <= kStillFrames ? 0.0 : kStep * (k - kStillFrames); }

// A tiny RobotCar traversal: stereo.timestamps, 32x24 Bayer PNGs in
// stereo/centre, vo/vo.csv driving straight ahead.
void WriteTraversal(const fs::path& dir, int vo_rows = kFrames - 1) {
  std::string timestamps;
  const cv::Mat mosaic(24, 32, CV_8UC1, cv::Scalar(90));
  fs::create_directories(dir / "stereo" / "centre");
  for (int k = 0; k < kFrames; ++k) {
    timestamps += Concat(FrameTime(k), " 1\n");
    ASSERT_TRUE(
        cv::imwrite((dir / "stereo" / "centre" / Concat(FrameTime(k), ".png")).string(), mosaic));
  }
  WriteText(dir / "stereo.timestamps", timestamps);
  std::string vo = "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw\n";
  for (int k = 1; k <= vo_rows; ++k) {
    vo += Concat(FrameTime(k), ",", FrameTime(k - 1), ",", Position(k) - Position(k - 1),
                 ",0,0,0,0,0\n");
  }
  WriteText(dir / "vo" / "vo.csv", vo);
}

// The labels the estimate should give, from the known positions alone.
size_t ExpectedMovingLabels(double min_motion) {
  size_t count = 0;
  double last = 0;
  for (int k = 0; k < kFrames; ++k) {
    if (count == 0 || Position(k) - last >= min_motion - 1e-9) {
      ++count;
      last = Position(k);
    }
  }
  return count;
}

class ManifestCheck : public ::testing::Test {
 protected:
  fs::path Root() const { return temp_.path() / "root"; }
  fs::path List(const std::vector<std::string>& names) {
    std::string text = "# test list\ntraversal,reason\n";
    for (const auto& name : names) text += name + ",test\n";
    const fs::path list = temp_.path() / "list.csv";
    WriteText(list, text);
    return list;
  }
  ManifestCheckOptions Options(const fs::path& list) const {
    ManifestCheckOptions options;
    options.root = Root();
    options.list_file = list;
    return options;
  }
  TraversalCheck CheckOne(const std::string& name,
                          ManifestCheckOptions options = ManifestCheckOptions()) {
    options.root = Root();
    options.list_file = List({name});
    options.Validate();
    return CheckTraversal(Root() / name, name, options);
  }
  static bool HasReason(const TraversalCheck& check, const std::string& text) {
    for (const auto& reason : check.reasons) {
      if (reason.find(text) != std::string::npos) return true;
    }
    return false;
  }
  static bool HasNote(const TraversalCheck& check, const std::string& text) {
    for (const auto& note : check.notes) {
      if (note.find(text) != std::string::npos) return true;
    }
    return false;
  }
  TempDir temp_;
};

TEST_F(ManifestCheck, CompleteTraversalIsOkWithIndependentLabelCount) {
  WriteTraversal(Root() / "good");
  const TraversalCheck check = CheckOne("good");
  EXPECT_EQ(check.verdict, TraversalVerdict::kOk) << check.VerdictLine();
  EXPECT_EQ(check.frames, static_cast<size_t>(kFrames));
  EXPECT_TRUE(check.has_vo);
  EXPECT_FALSE(check.has_ins);
  EXPECT_TRUE(HasNote(check, "no gps/ins.csv"));
  EXPECT_DOUBLE_EQ(check.vo_coverage, 1.0);
  EXPECT_EQ(check.label_frames, static_cast<size_t>(kFrames));
  EXPECT_EQ(check.moving_labels, ExpectedMovingLabels(0.5));
  EXPECT_EQ(check.moving_labels, 10u);  // t0, then every 0.6 m up to 5.4 m
  EXPECT_EQ(check.VerdictLine().rfind("good: OK: 40 frames, VO 100.0%, INS absent, ~10 labels", 0),
            0u)
      << check.VerdictLine();

  ManifestCheckOptions options;
  options.min_motion = 1.0;
  EXPECT_EQ(CheckOne("good", options).moving_labels, ExpectedMovingLabels(1.0));
  options.min_motion = 0;
  options.stride = 3;
  const TraversalCheck strided = CheckOne("good", options);
  EXPECT_EQ(strided.label_frames, static_cast<size_t>((kFrames + 2) / 3));
  EXPECT_EQ(strided.moving_labels, strided.label_frames);
  options.stride = 1;
  options.require_ins = true;
  const TraversalCheck need_ins = CheckOne("good", options);
  EXPECT_EQ(need_ins.verdict, TraversalVerdict::kIncomplete);
  EXPECT_TRUE(HasReason(need_ins, "no gps/ins.csv"));
}

TEST_F(ManifestCheck, PlantedGapsAreEachReported) {
  // Three listed images deleted.
  WriteTraversal(Root() / "holes");
  for (int k : {5, 6, 20})
    fs::remove(Root() / "holes" / "stereo" / "centre" / Concat(FrameTime(k), ".png"));
  const TraversalCheck holes = CheckOne("holes");
  EXPECT_EQ(holes.verdict, TraversalVerdict::kIncomplete);
  EXPECT_EQ(holes.images_missing, 3u);
  EXPECT_TRUE(HasReason(holes, "3 of 40 stereo/centre images missing")) << holes.VerdictLine();
  bool named = false;
  for (const auto& problem : holes.problems) {
    named = named || problem.message.find(Concat(FrameTime(20))) != std::string::npos;
  }
  EXPECT_TRUE(named);

  // No VO at all.
  WriteTraversal(Root() / "novo");
  fs::remove_all(Root() / "novo" / "vo");
  const TraversalCheck novo = CheckOne("novo");
  EXPECT_EQ(novo.verdict, TraversalVerdict::kIncomplete);
  EXPECT_TRUE(HasReason(novo, "no vo/vo.csv"));
  EXPECT_EQ(novo.moving_labels, 0u);

  // VO with a broken header.
  WriteTraversal(Root() / "badvo");
  WriteText(Root() / "badvo" / "vo" / "vo.csv", "garbage\n1,2,3\n");
  const TraversalCheck badvo = CheckOne("badvo");
  EXPECT_EQ(badvo.verdict, TraversalVerdict::kIncomplete);
  EXPECT_TRUE(HasReason(badvo, "vo/vo.csv unreadable")) << badvo.VerdictLine();

  // VO ending half way: covers frames 0..19 only.
  WriteTraversal(Root() / "shortvo", kFrames / 2 - 1);
  const TraversalCheck shortvo = CheckOne("shortvo");
  EXPECT_EQ(shortvo.verdict, TraversalVerdict::kIncomplete);
  EXPECT_DOUBLE_EQ(shortvo.vo_coverage, 0.5);
  EXPECT_TRUE(HasReason(shortvo, "VO covers only 50.0% of the frames")) << shortvo.VerdictLine();
  EXPECT_EQ(shortvo.label_frames, static_cast<size_t>(kFrames / 2));
  ManifestCheckOptions lenient;
  lenient.min_vo_coverage = 0.4;
  EXPECT_EQ(CheckOne("shortvo", lenient).verdict, TraversalVerdict::kOk);

  // No timestamps file: frames come from the directory, which pairs must not trust.
  WriteTraversal(Root() / "nots");
  fs::remove(Root() / "nots" / "stereo.timestamps");
  const TraversalCheck nots = CheckOne("nots");
  EXPECT_EQ(nots.verdict, TraversalVerdict::kIncomplete);
  EXPECT_TRUE(HasReason(nots, "no timestamps file")) << nots.VerdictLine();

  // Camera directory absent.
  WriteTraversal(Root() / "nocam");
  fs::remove_all(Root() / "nocam" / "stereo");
  EXPECT_EQ(CheckOne("nocam").verdict, TraversalVerdict::kIncomplete);

  // An unreadable image is only found when decoding.
  WriteTraversal(Root() / "corrupt");
  WriteText(Root() / "corrupt" / "stereo" / "centre" / Concat(FrameTime(7), ".png"), "not a png");
  ManifestCheckOptions decode;
  decode.check_images = true;
  const TraversalCheck corrupt = CheckOne("corrupt", decode);
  EXPECT_EQ(corrupt.verdict, TraversalVerdict::kIncomplete);
  EXPECT_EQ(corrupt.images_bad, 1u);
  EXPECT_TRUE(HasReason(corrupt, "1 of 40 stereo/centre images unreadable"))
      << corrupt.VerdictLine();
}

TEST_F(ManifestCheck, NotesDoNotBlock) {
  // An extra image not in the timestamps file, and a VO chain break.
  WriteTraversal(Root() / "notes");
  WriteText(Root() / "notes" / "stereo" / "centre" / Concat(FrameTime(kFrames + 5), ".png"), "x");
  std::string vo = ReadFileToString(Root() / "notes" / "vo" / "vo.csv");
  // Row k=30 gets a destination that is not the previous source: a break.
  const std::string row30 = Concat(FrameTime(30), ",", FrameTime(29), ",");
  const size_t at = vo.find(row30);
  ASSERT_NE(at, std::string::npos);
  vo.replace(at, row30.size(), Concat(FrameTime(30), ",", FrameTime(29) - 1000, ","));
  WriteText(Root() / "notes" / "vo" / "vo.csv", vo);

  const TraversalCheck check = CheckOne("notes");
  EXPECT_EQ(check.verdict, TraversalVerdict::kOk) << check.VerdictLine();
  EXPECT_EQ(check.images_unlisted, 1u);
  EXPECT_TRUE(HasNote(check, "1 stereo/centre images not in the timestamps file"));
  EXPECT_EQ(check.vo_chain_breaks, 1u);
  EXPECT_TRUE(HasNote(check, "1 VO chain breaks"));
  // The break spans (t29, t30]: no frame lies strictly inside, so all frames
  // count, and the label count restarts after it.
  EXPECT_EQ(check.label_frames, static_cast<size_t>(kFrames));
  EXPECT_GE(check.moving_labels, ExpectedMovingLabels(0.5));
}

TEST_F(ManifestCheck, RunOverAListWithVerdictsAndCsv) {
  WriteTraversal(Root() / "good");
  WriteTraversal(Root() / "novo");
  fs::remove_all(Root() / "novo" / "vo");
  ManifestCheckOptions options = Options(List({"good", "absent", "novo"}));
  options.out = temp_.path() / "report" / "check.csv";
  const ManifestCheckReport report = RunManifestCheck(options);
  ASSERT_EQ(report.traversals.size(), 3u);
  EXPECT_EQ(report.traversals[0].verdict, TraversalVerdict::kOk);
  EXPECT_EQ(report.traversals[1].verdict, TraversalVerdict::kMissing);
  EXPECT_EQ(report.traversals[2].verdict, TraversalVerdict::kIncomplete);
  EXPECT_FALSE(report.AllOk());
  EXPECT_EQ(report.EstimatedLabels(), ExpectedMovingLabels(0.5));
  const std::string text = FormatManifestCheck(report);
  EXPECT_NE(text.find("absent: MISSING: no directory"), std::string::npos) << text;
  EXPECT_NE(text.find("novo: INCOMPLETE: no vo/vo.csv"), std::string::npos) << text;
  EXPECT_NE(text.find("1 OK, 1 INCOMPLETE, 1 MISSING of 3 traversals"), std::string::npos) << text;
  const std::string csv = ReadFileToString(options.out);
  EXPECT_NE(csv.find("\ngood,OK,40,0,0,0,1,1.0000,0,0.0000,40,10,\n"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\nabsent,MISSING,"), std::string::npos);

  options.root = temp_.path() / "nope";
  EXPECT_THROW(RunManifestCheck(options), Error);
  options.root = Root();
  options.camera = "stereo/middle";
  EXPECT_THROW(options.Validate(), Error);
  options.camera = "stereo/centre";
  options.min_motion = -1;
  EXPECT_THROW(options.Validate(), Error);
}

TEST_F(ManifestCheck, EveryFieldDefinedOnceAndTheReportHeaderIsTheCommandLine) {
  fs::create_directories(Root());
  const ManifestCheckOptions base = Options(List({"good"}));
  // The paths mutate to a directory that does not exist, which Validate refuses.
  testing::ExpectEveryFieldDefinedOnce(base, {{"camera", "stereo/left"}},
                                       {"root", "models_dir", "extrinsics_dir"});
  EXPECT_EQ(base.CommandLine(),
            "bipm manifest check " + Root().string() + " --list " + List({"good"}).string() +
                " --camera stereo/centre --stride 1 --min-motion 0.5 --min-vo-coverage 0.9");
  ManifestCheckOptions o = base;
  o.require_ins = o.check_images = true;
  o.models_dir = Root();
  o.out = temp_.path() / "check.csv";
  o.max_problems = 1;
  EXPECT_EQ(o.CommandLine(),
            base.CommandLine() + " --require-ins --check-images --models-dir " + Root().string());

  WriteTraversal(Root() / "good");
  const ManifestCheckReport report = RunManifestCheck(o);
  const std::string csv = ReadFileToString(o.out);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "# " + o.CommandLine() + "; list hash " + report.list_hash);
}

TEST_F(ManifestCheck, MaxProblemsLimitsTheProblemsListed) {
  WriteTraversal(Root() / "gaps");
  for (int k : {3, 5, 7})
    fs::remove(Root() / "gaps" / "stereo" / "centre" / Concat(FrameTime(k), ".png"));
  ManifestCheckOptions options = Options(List({"gaps"}));
  options.max_problems = 1;
  ManifestCheckReport report = RunManifestCheck(options);
  ASSERT_GE(report.traversals.at(0).problems.size(), 3u);
  const size_t problems = report.traversals[0].problems.size();
  auto count = [](const std::string& text) {
    size_t n = 0;
    for (size_t at = text.find("  problem: "); at != std::string::npos;
         at = text.find("  problem: ", at + 1))
      ++n;
    return n;
  };
  std::string text = FormatManifestCheck(report);
  EXPECT_EQ(count(text), 1u) << text;
  EXPECT_NE(text.find(Concat("... and ", problems - 1, " more problems")), std::string::npos)
      << text;
  report.options.max_problems = -1;
  EXPECT_EQ(count(FormatManifestCheck(report)), problems);
}

TEST_F(ManifestCheck, ValidateNamesTheOption) {
  fs::create_directories(Root());
  const ManifestCheckOptions base = Options(List({"good"}));
  ManifestCheckOptions o = base;
  o.stride = 0;
  testing::ExpectError(o, "manifest check: --stride must be in [1, 1e+06], got 0");
  o = base;
  o.camera = "stereo/middle";
  testing::ExpectError(o, "manifest check: --camera: unknown camera 'stereo/middle'");
  o = base;
  o.min_vo_coverage = 1.5;
  testing::ExpectError(o, "manifest check: --min-vo-coverage must be in [0, 1]");
  o = base;
  o.max_problems = -2;
  testing::ExpectError(o, "manifest check: --max-problems");
  o = base;
  o.root = temp_.path() / "nope";
  testing::ExpectError(o, "manifest check: root: " + o.root.string() + " is not a directory");
  o = base;
  o.models_dir = temp_.path() / "nope";
  testing::ExpectError(o, "manifest check: --models-dir: ");
  o = base;
  o.list_file.clear();
  testing::ExpectError(o, "manifest check: --list is required");
  // A camera given with a trailing slash is the same camera (the CLI's habit).
  o = base;
  o.camera = "stereo/centre/";
  WriteTraversal(Root() / "good");
  EXPECT_EQ(RunManifestCheck(o).options.camera, "stereo/centre");
}

TEST_F(ManifestCheck, CliExitStatus) {
  WriteTraversal(Root() / "good");
  const std::string exe = testing::BipmExecutable();
  std::string output;
  EXPECT_EQ(testing::RunCommand(
                exe + " manifest check " + Root().string() + " --list " + List({"good"}).string(),
                &output),
            0)
      << output;
  EXPECT_NE(output.find("good: OK: 40 frames"), std::string::npos) << output;
  EXPECT_NE(testing::RunCommand(exe + " manifest check " + Root().string() + " --list " +
                                    List({"good", "absent"}).string(),
                                &output),
            0);
  EXPECT_NE(output.find("absent: MISSING"), std::string::npos) << output;
  EXPECT_NE(output.find("1 of 2 traversals are not usable"), std::string::npos) << output;
}

// The real writer of the project's synthetic traversals, read by the check:
// the formats agree, INS is found, and a planted gap is still caught.
TEST_F(ManifestCheck, SynthTraversal) {
  const std::string exe = testing::BipmExecutable();
  std::string output;
  if (testing::RunCommand(exe + " synth --help", &output) != 0) {
    GTEST_SKIP() << "bipm synth not available";
  }
  const fs::path dir = Root() / "synth";
  ASSERT_EQ(testing::RunCommand(
                exe + " --log-level warning synth --preset test --frames 12 --out " + dir.string(),
                &output),
            0)
      << output;
  ManifestCheckOptions options;
  options.require_ins = true;
  options.check_images = true;
  options.models_dir = dir / "models";
  const TraversalCheck check = CheckOne("synth", options);
  EXPECT_EQ(check.verdict, TraversalVerdict::kOk) << check.VerdictLine();
  EXPECT_EQ(check.frames, 12u);
  EXPECT_TRUE(check.has_ins);
  EXPECT_DOUBLE_EQ(check.ins_coverage, 1.0);
  EXPECT_GT(check.moving_labels, 0u);
  EXPECT_LE(check.moving_labels, check.label_frames);

  fs::remove(dir / "gps" / "ins.csv");
  const TraversalCheck no_ins = CheckOne("synth", options);
  EXPECT_EQ(no_ins.verdict, TraversalVerdict::kIncomplete);
  EXPECT_TRUE(HasReason(no_ins, "no gps/ins.csv")) << no_ins.VerdictLine();
}

}  // namespace
}  // namespace bipm
