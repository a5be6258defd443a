// Fault injection over whole commands: a `bipm synth --preset test` traversal
// is generated once, each test copies it, plants one kind of fault and runs
// the real `bipm` executable. Every test asserts the outcome (a message that
// names the file or frame, the frame skipped and counted, or a clean stop) and
// that no output is half written (no temporary files left, every PNG decodes).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "bev/calibration.h"
#include "camera/sdk_model.h"
#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/shard.h"
#include "dataset/dataset_lock.h"
#include "dataset/dataset_writer.h"
#include "dataset/pairs_manifest.h"
#include "robotcar/image.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::WriteText;

using testing::BipmExecutable;
using testing::RunCommand;
using testing::TempDir;

const fs::path kCalib = fs::path(BIPM_SOURCE_DIR) / "calib/synth/test.yaml";
constexpr int kFrames = 24;

std::string Quote(const fs::path& path) { return "'" + path.string() + "'"; }

// The clean traversal, generated once for the whole binary.
class Traversal : public ::testing::Environment {
 public:
  void SetUp() override {
    dir_ = std::make_unique<TempDir>("bipm_reliability");
    path_ = dir_->path() / "clean";
    std::string output;
    const int rc = RunCommand(Concat(BipmExecutable(), " synth --preset test --frames ", kFrames,
                                     " --out ", Quote(path_)),
                              &output);
    ASSERT_EQ(rc, 0) << output;
  }
  void TearDown() override { dir_.reset(); }
  static const fs::path& path() { return path_; }

 private:
  std::unique_ptr<TempDir> dir_;
  static fs::path path_;
};
fs::path Traversal::path_;

struct CommandResult {
  int rc = -1;
  std::string output;
};

CommandResult Bipm(const std::string& args, const std::string& env = "") {
  CommandResult run;
  run.rc = RunCommand(env + " " + BipmExecutable() + " " + args, &run.output);
  return run;
}

class Faults : public ::testing::Test {
 protected:
  void SetUp() override {
    traversal_ = tmp_.path() / "traversal";
    fs::copy(Traversal::path(), traversal_, fs::copy_options::recursive);
    for (const auto& entry : fs::directory_iterator(traversal_ / "stereo/centre")) {
      frames_.push_back(entry.path());
    }
    std::sort(frames_.begin(), frames_.end());
    ASSERT_EQ(frames_.size(), static_cast<size_t>(kFrames));
  }
  std::string Frame(int i) const { return frames_[i].stem().string(); }
  fs::path Out(const std::string& name) const { return tmp_.path() / name; }

  TempDir tmp_{"bipm_fault"};
  fs::path traversal_;
  std::vector<fs::path> frames_;  // sorted by timestamp
};

std::vector<std::string> Lines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

void WriteLines(const fs::path& path, const std::vector<std::string>& lines) {
  std::string text;
  for (const auto& line : lines) text += line + "\n";
  WriteText(path, text);
}

// No temporary file of WriteFileAtomic is left and every PNG decodes.
// Returns the number of PNGs.
int ExpectNoHalfWrittenOutput(const fs::path& dir) {
  int pngs = 0;
  if (!fs::exists(dir)) return 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    const std::string name = entry.path().filename().string();
    EXPECT_EQ(name.find(".tmp."), std::string::npos) << "temporary file left: " << entry.path();
    if (entry.path().extension() == ".png") {
      ++pngs;
      EXPECT_FALSE(cv::imread(entry.path().string(), cv::IMREAD_UNCHANGED).empty())
          << "undecodable PNG: " << entry.path();
    }
  }
  return pngs;
}

int CountPngs(const fs::path& dir) {
  int n = 0;
  if (!fs::exists(dir)) return 0;
  for (const auto& entry : fs::directory_iterator(dir)) n += entry.path().extension() == ".png";
  return n;
}

// Byte hash of every file of a dataset, by relative path.
std::map<std::string, std::string> HashTree(const fs::path& dir) {
  std::map<std::string, std::string> hashes;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    hashes[fs::relative(entry.path(), dir).string()] = HashHex(ReadFileToString(entry.path()));
  }
  return hashes;
}

std::string IpmArgs(const fs::path& traversal, const fs::path& out) {
  return Concat("ipm ", Quote(traversal), " --calib ", Quote(kCalib), " --out ", Quote(out),
                " --no-progress");
}
std::string PairsArgs(const fs::path& traversal, const fs::path& out) {
  return Concat("pairs ", Quote(traversal), " --calib ", Quote(kCalib), " --out ", Quote(out),
                " --no-progress");
}

// --- images -------------------------------------------------------------------

TEST_F(Faults, CorruptImagesAreSkippedAndCountedByIpmInfoAndPairs) {
  const std::string truncated = ReadFileToString(frames_[3]).substr(0, 300);
  WriteText(frames_[3], truncated);
  WriteText(frames_[5], "");
  WriteText(frames_[7], "this is not a PNG image\n");

  const CommandResult info = Bipm(Concat("info ", Quote(traversal_), " --check-images"));
  EXPECT_EQ(info.rc, 0) << info.output;
  EXPECT_NE(info.output.find("Problems (3)"), std::string::npos) << info.output;
  for (int i : {3, 5, 7}) EXPECT_NE(info.output.find(frames_[i].string()), std::string::npos);
  EXPECT_NE(info.output.find("truncated or corrupt PNG"), std::string::npos);
  EXPECT_NE(info.output.find("only 0 bytes"), std::string::npos);

  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")));
  EXPECT_EQ(ipm.rc, 0) << ipm.output;
  EXPECT_NE(ipm.output.find(Concat(kFrames - 3, " of ", kFrames, " frames written")),
            std::string::npos)
      << ipm.output;
  EXPECT_NE(ipm.output.find("(3 skipped)"), std::string::npos) << ipm.output;
  for (int i : {3, 5, 7}) {
    EXPECT_NE(ipm.output.find("skipped frame " + Frame(i)), std::string::npos) << ipm.output;
  }
  EXPECT_EQ(CountPngs(Out("ipm") / "ipm"), kFrames - 3);
  ExpectNoHalfWrittenOutput(Out("ipm"));

  const CommandResult pairs = Bipm(PairsArgs(traversal_, Out("pairs")));
  EXPECT_EQ(pairs.rc, 0) << pairs.output;
  EXPECT_NE(pairs.output.find("unreadable 3"), std::string::npos) << pairs.output;
  EXPECT_GT(ExpectNoHalfWrittenOutput(Out("pairs")), 0);
}

TEST_F(Faults, PngOfWrongSizeBitDepthOrChannelsIsSkippedWithItsName) {
  ASSERT_TRUE(cv::imwrite(frames_[2].string(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(90))));
  ASSERT_TRUE(cv::imwrite(frames_[4].string(), cv::Mat(240, 320, CV_16UC1, cv::Scalar(900))));
  ASSERT_TRUE(cv::imwrite(frames_[6].string(), cv::Mat(240, 320, CV_8UC3, cv::Scalar(1, 2, 3))));
  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")));
  EXPECT_EQ(ipm.rc, 0) << ipm.output;
  EXPECT_NE(ipm.output.find("(3 skipped)"), std::string::npos) << ipm.output;
  for (int i : {2, 4, 6}) {
    EXPECT_NE(ipm.output.find(frames_[i].string()), std::string::npos) << ipm.output;
  }
  EXPECT_EQ(CountPngs(Out("ipm") / "ipm"), kFrames - 3);
  ExpectNoHalfWrittenOutput(Out("ipm"));
}

TEST_F(Faults, HugePngHeaderIsRefusedBeforeDecoding) {
  // A valid signature and IHDR claiming 100000 x 100000 pixels, no data.
  std::string png = "\x89PNG\r\n\x1a\n";
  png += std::string("\0\0\0\x0dIHDR", 8);
  png += std::string("\x00\x01\x86\xa0\x00\x01\x86\xa0\x08\x00\x00\x00\x00", 13);
  png += std::string("\0\0\0\0", 4);  // CRC (not checked before the size)
  WriteText(frames_[1], png);
  try {
    LoadBayerImage(frames_[1], BayerPattern::kGBRG);
    FAIL() << "a 100000x100000 header was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(frames_[1].string()), std::string::npos) << e.what();
  }
  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")));
  EXPECT_EQ(ipm.rc, 0) << ipm.output;
  EXPECT_NE(ipm.output.find("skipped frame " + Frame(1)), std::string::npos) << ipm.output;
  EXPECT_NE(ipm.output.find("(1 skipped)"), std::string::npos) << ipm.output;
}

TEST_F(Faults, FrameListedInTimestampsButMissingIsSkippedAndCounted) {
  fs::remove(frames_[8]);
  const CommandResult info = Bipm(Concat("info ", Quote(traversal_)));
  EXPECT_EQ(info.rc, 0) << info.output;
  EXPECT_NE(info.output.find(Concat(kFrames - 1, " of ", kFrames, " present, 1 missing")),
            std::string::npos)
      << info.output;
  EXPECT_NE(info.output.find("frame " + Frame(8) + " listed in stereo.timestamps"),
            std::string::npos)
      << info.output;
  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")));
  EXPECT_EQ(ipm.rc, 0) << ipm.output;
  EXPECT_NE(ipm.output.find("skipped frame " + Frame(8)), std::string::npos) << ipm.output;
  EXPECT_EQ(CountPngs(Out("ipm") / "ipm"), kFrames - 1);
}

// --- timestamps, VO, INS --------------------------------------------------------

TEST_F(Faults, DuplicatedAndOutOfOrderTimestampsAreReportedByLine) {
  auto lines = Lines(traversal_ / "stereo.timestamps");
  ASSERT_EQ(lines.size(), static_cast<size_t>(kFrames));
  lines.insert(lines.begin() + 5, lines[4]);  // line 6 repeats line 5
  std::swap(lines[11], lines[12]);            // line 13 goes backwards
  WriteLines(traversal_ / "stereo.timestamps", lines);
  const CommandResult info = Bipm(Concat("info ", Quote(traversal_)));
  EXPECT_EQ(info.rc, 0) << info.output;
  EXPECT_NE(info.output.find("stereo.timestamps:6"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("stereo.timestamps:13"), std::string::npos) << info.output;
  // The duplicate and the backward entry are dropped; every frame still has
  // its image except the one whose entry was dropped as backwards.
  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")));
  EXPECT_EQ(ipm.rc, 0) << ipm.output;
  EXPECT_EQ(CountPngs(Out("ipm") / "ipm"), kFrames - 1) << ipm.output;
  ExpectNoHalfWrittenOutput(Out("ipm"));
}

TEST_F(Faults, VoRowWithNanIsSkippedAndNamedByLine) {
  auto lines = Lines(traversal_ / "vo/vo.csv");
  auto fields = SplitString(lines[6], ',');
  fields[2] = "nan";
  std::string row;
  for (size_t i = 0; i < fields.size(); ++i) row += (i ? "," : "") + fields[i];
  lines[6] = row;  // line 7 of the file
  WriteLines(traversal_ / "vo/vo.csv", lines);
  const CommandResult info = Bipm(Concat("info ", Quote(traversal_)));
  EXPECT_EQ(info.rc, 0) << info.output;
  EXPECT_NE(info.output.find("vo.csv:7"), std::string::npos) << info.output;
  const CommandResult pairs = Bipm(PairsArgs(traversal_, Out("pairs")));
  EXPECT_EQ(pairs.rc, 0) << pairs.output;
  ExpectNoHalfWrittenOutput(Out("pairs"));
}

TEST_F(Faults, VoChainBreakIsReportedAndFramesInsideItCounted) {
  auto lines = Lines(traversal_ / "vo/vo.csv");
  lines.erase(lines.begin() + 10, lines.begin() + 13);  // three rows missing
  WriteLines(traversal_ / "vo/vo.csv", lines);
  const CommandResult info = Bipm(Concat("info ", Quote(traversal_)));
  EXPECT_EQ(info.rc, 0) << info.output;
  EXPECT_NE(info.output.find("1 chain breaks"), std::string::npos) << info.output;
  EXPECT_EQ(info.output.find(" 0 frames inside VO chain breaks"), std::string::npos) << info.output;
  const CommandResult pairs = Bipm(PairsArgs(traversal_, Out("pairs")));
  EXPECT_EQ(pairs.rc, 0) << pairs.output;
  EXPECT_GT(ExpectNoHalfWrittenOutput(Out("pairs")), 0);
}

TEST_F(Faults, InsMissingForPartOfTheDriveLowersCoverageWithoutFailing) {
  auto lines = Lines(traversal_ / "gps/ins.csv");
  const size_t keep = 1 + (lines.size() - 1) / 2;  // header + first half
  lines.resize(keep);
  WriteLines(traversal_ / "gps/ins.csv", lines);
  const CommandResult info = Bipm(Concat("info ", Quote(traversal_)));
  EXPECT_EQ(info.rc, 0) << info.output;
  EXPECT_EQ(info.output.find("INS 100.0%"), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("INS "), std::string::npos) << info.output;
  const CommandResult pairs = Bipm(PairsArgs(traversal_, Out("pairs")));
  EXPECT_EQ(pairs.rc, 0) << pairs.output;
  ExpectNoHalfWrittenOutput(Out("pairs"));
}

// --- outputs ----------------------------------------------------------------------

TEST_F(Faults, UnwritableOutputDirectoryStopsWithItsName) {
  WriteText(Out("a_file"), "x");  // --out below a regular file cannot be created
  for (const std::string& args : {IpmArgs(traversal_, Out("a_file") / "ipm"),
                                  PairsArgs(traversal_, Out("a_file") / "pairs")}) {
    const CommandResult run = Bipm(args);
    EXPECT_EQ(run.rc, 1) << args << "\n" << run.output;  // an error, not a signal
    EXPECT_NE(run.output.find((Out("a_file")).string()), std::string::npos) << run.output;
  }
}

TEST_F(Faults, WriteFailureStopsCleanlyAndARerunCompletes) {
  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")), "BIPM_FAIL_WRITES_AFTER=5");
  EXPECT_NE(ipm.rc, 0) << ipm.output;
  EXPECT_NE(ipm.output.find("write failed"), std::string::npos) << ipm.output;
  EXPECT_LE(CountPngs(Out("ipm") / "ipm"), 5);
  ExpectNoHalfWrittenOutput(Out("ipm"));

  const CommandResult failed =
      Bipm(PairsArgs(traversal_, Out("pairs")), "BIPM_FAIL_WRITES_AFTER=30");
  EXPECT_NE(failed.rc, 0) << failed.output;
  EXPECT_NE(failed.output.find("write failed"), std::string::npos) << failed.output;
  ExpectNoHalfWrittenOutput(Out("pairs"));
  const CommandResult resumed = Bipm(PairsArgs(traversal_, Out("pairs")));
  EXPECT_EQ(resumed.rc, 0) << resumed.output;
  const CommandResult clean = Bipm(PairsArgs(traversal_, Out("clean")));
  EXPECT_EQ(clean.rc, 0) << clean.output;
  EXPECT_EQ(HashTree(Out("pairs")), HashTree(Out("clean")));
}

// Starts bipm with default signal dispositions, output to a log file.
pid_t Spawn(const std::string& args, const fs::path& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    signal(SIGINT, SIG_DFL);
    const std::string command =
        "exec " + BipmExecutable() + " " + args + " >" + Quote(log) + " 2>&1";
    execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

int CountFiles(const fs::path& dir) {
  std::error_code ec;
  int n = 0;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) ++n;
  return n;
}

class Interrupt : public Faults, public ::testing::WithParamInterface<int> {};

TEST_P(Interrupt, PairsKilledMidRunThenResumedEqualsAnUninterruptedRun) {
  const int signal_number = GetParam();
  const fs::path out = Out("pairs");
  const pid_t pid = Spawn(PairsArgs(traversal_, out), Out("log"));
  ASSERT_GT(pid, 0);
  // Wait until some items are complete, then interrupt.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  bool exited = false;
  int status = 0;
  while (CountFiles(out / ".items") < 4 && std::chrono::steady_clock::now() < deadline) {
    if (waitpid(pid, &status, WNOHANG) == pid) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_FALSE(exited) << "pairs finished before it could be interrupted";
  kill(pid, signal_number);
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  EXPECT_TRUE(WIFSIGNALED(status) || WEXITSTATUS(status) != 0);
  const int done = CountFiles(out / ".items");
  EXPECT_LT(done, kFrames) << "the run was not interrupted";
  // The dead run's lock is left behind; it is stale and the resume takes it over.
  EXPECT_TRUE(fs::exists(out / DatasetLock::kFileName));
  // Every output on disk is whole (a killed process can leave its own
  // temporary files behind; they are hidden names that resume ignores).
  for (const auto& entry : fs::recursive_directory_iterator(out)) {
    if (entry.path().extension() == ".png" &&
        entry.path().filename().string().find(".tmp.") == std::string::npos) {
      EXPECT_FALSE(cv::imread(entry.path().string(), cv::IMREAD_UNCHANGED).empty()) << entry.path();
    }
  }

  const CommandResult resumed = Bipm(PairsArgs(traversal_, out));
  EXPECT_EQ(resumed.rc, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("taking over the stale dataset lock"), std::string::npos)
      << resumed.output;
  ExpectNoHalfWrittenOutput(out);
  const CommandResult clean = Bipm(PairsArgs(traversal_, Out("clean")));
  EXPECT_EQ(clean.rc, 0) << clean.output;
  EXPECT_EQ(HashTree(out), HashTree(Out("clean")));
}

INSTANTIATE_TEST_SUITE_P(Signals, Interrupt, ::testing::Values(SIGINT, SIGKILL),
                         [](const auto& info) {
                           return std::string(info.param == SIGINT ? "SIGINT" : "SIGKILL");
                         });

// --- input limits -------------------------------------------------------------------

TEST(InputLimits, LutClaimingTenToTheTwelveEntriesIsRefusedBeforeReading) {
  TempDir tmp;
  const fs::path lut = tmp.path() / "model_distortion_lut.bin";
  WriteText(lut, std::string(64, '\0'));
  std::vector<double> lut_x, lut_y;
  try {
    ReadSdkLut(lut, 1000000, 1000000, &lut_x, &lut_y);  // 10^12 entries
    FAIL() << "accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(lut.string()), std::string::npos) << e.what();
  }
  EXPECT_TRUE(lut_x.empty());
}

TEST_F(Faults, GridOfBillionCellsIsRefusedByTheCalibration) {
  // 16 m x 8 m at 0.25 mm: 64000 x 32000 = 2.05e9 cells.
  const CommandResult ipm = Bipm(IpmArgs(traversal_, Out("ipm")) + " --set bev.resolution=0.00025");
  EXPECT_EQ(ipm.rc, 1) << ipm.output;
  EXPECT_NE(ipm.output.find("cells is more than the limit"), std::string::npos) << ipm.output;
  EXPECT_FALSE(fs::exists(Out("ipm") / "ipm.yaml"));
}

// --- regressions found by fuzzing (tests/fuzz) ------------------------------------

// fuzz_calibration: a string with a control character was written raw inside
// double quotes, so the saved file read back differently (or not at all).
TEST(FuzzRegressions, CalibrationStringsWithControlCharactersRoundTrip) {
  Calibration calib;
  calib.camera_dir = "stereo/centre\x14\nx\t\x7f";
  calib.model.sdk_name = "name\rwith\x01";
  const std::string yaml = CalibrationToYaml(calib);
  const Calibration again = CalibrationFromYaml(yaml, "again.yaml", "/");
  EXPECT_EQ(again.camera_dir, calib.camera_dir);
  EXPECT_EQ(again.model.sdk_name, calib.model.sdk_name);
  EXPECT_EQ(CalibrationToYaml(again), yaml);
}

// Found by the 10-minute fuzz run: a YAML complex key ("? ...") escaped as
// yaml-cpp's TypedBadConversion instead of an InputError naming the file.
TEST(FuzzRegressions, CalibrationWithAComplexKeyIsAnInputErrorNamingTheFile) {
  const std::string yaml = CalibrationToYaml(Calibration());
  for (const std::string& bad : {yaml + "? {multiple_of: 16}\n: 1\n", yaml + "? [a, b]\n: 2\n",
                                 std::string("bev:\n  ? {x: 1}\n  : 0.05\n")}) {
    try {
      CalibrationFromYaml(bad, "complex.yaml", "/");
      ADD_FAILURE() << "accepted:\n" << bad;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("complex.yaml"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("not a name"), std::string::npos) << e.what();
    }
  }
}

// Found by the 10-minute fuzz run: a record with latitude 5.9e62 parsed, and
// its fixed-point text did not parse back to the same number.
TEST(FuzzRegressions, ItemRecordWithOutOfRangeNumbersIsAnInputError) {
  PairRecord record;
  record.id = "t_0000";
  record.status = "ok";
  const std::string good = FormatRecordJson(record);
  EXPECT_NO_THROW(ParseRecordJson(good, "good.json"));
  for (const char* field_text : {"\"latitude\":0.0", "\"longitude\":0.0", "\"coverage\":0.0"}) {
    const std::string field = field_text;
    const std::string name = field.substr(1, field.find('"', 1) - 1);
    std::string bad = good;
    const size_t at = bad.find("\"" + name + "\":");
    ASSERT_NE(at, std::string::npos) << name << " in " << good;
    const size_t end = bad.find_first_of(",}", at);
    bad.replace(at, end - at, "\"" + name + "\":5.8888888888888893e62");
    try {
      ParseRecordJson(bad, "bad.json");
      ADD_FAILURE() << "accepted " << bad;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
}

// --- calibrate ------------------------------------------------------------------------

std::string CalibrateArgs(const fs::path& traversal, const fs::path& out, int frames = 6) {
  return Concat("calibrate ", Quote(traversal), " --calib ", Quote(kCalib), " --out ", Quote(out),
                " --frames ", frames, " --threads 2");
}

// The files `bipm calibrate --out X` writes: X, X's report and overlay.
std::vector<fs::path> CalibrateOutputs(const fs::path& out) {
  const fs::path stem = out.parent_path() / out.stem();
  return {out, fs::path(stem.string() + ".report.yaml"), fs::path(stem.string() + ".overlay.png")};
}

// The first four frames are unreadable (truncated and zero-byte PNGs in
// turn): every pair that needs one of those frames is dropped with the frame
// and file named, the others still give the plane.
TEST_F(Faults, CalibrateSkipsBadFramesWithTheirNames) {
  for (int i = 0; i < 4; ++i) {
    WriteText(frames_[i], i % 2 ? "" : ReadFileToString(frames_[i]).substr(0, 200));
  }
  const fs::path out = Out("calib") / "refined.yaml";
  fs::create_directories(out.parent_path());
  const CommandResult run = Bipm(CalibrateArgs(traversal_, out, 12));
  ASSERT_EQ(run.rc, 0) << run.output;
  int named = 0;
  for (int i = 0; i < 4; ++i) {
    const size_t at = run.output.find("frame " + Frame(i) + " skipped: " + frames_[i].string());
    named += at != std::string::npos;
  }
  EXPECT_GE(named, 2) << run.output;
  EXPECT_NE(run.output.find("truncated or corrupt PNG"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("only 0 bytes"), std::string::npos) << run.output;
  const Calibration refined = LoadCalibration(out);
  EXPECT_NEAR(refined.road_plane.height, 1.62, 0.05);
  for (const auto& file : CalibrateOutputs(out)) EXPECT_TRUE(fs::exists(file)) << file;
  ExpectNoHalfWrittenOutput(out.parent_path());
}

TEST_F(Faults, CalibrateWithNoReadableFrameStopsAndWritesNothing) {
  for (const auto& frame : frames_) WriteText(frame, "not a PNG\n");
  const fs::path out = Out("calib") / "refined.yaml";
  fs::create_directories(out.parent_path());
  const CommandResult run = Bipm(CalibrateArgs(traversal_, out));
  EXPECT_EQ(run.rc, 1) << run.output;
  EXPECT_NE(run.output.find("skipped"), std::string::npos) << run.output;
  for (const auto& file : CalibrateOutputs(out)) EXPECT_FALSE(fs::exists(file)) << file;
  ExpectNoHalfWrittenOutput(out.parent_path());
}

TEST_F(Faults, CalibrateIntoAnUnwritablePlaceStopsWithItsName) {
  WriteText(Out("a_file"), "x");
  const fs::path out = Out("a_file") / "refined.yaml";
  const CommandResult run = Bipm(CalibrateArgs(traversal_, out));
  EXPECT_EQ(run.rc, 1) << run.output;
  EXPECT_NE(run.output.find(Out("a_file").string()), std::string::npos) << run.output;
}

// Each of the three writes fails in turn (overlay, report, calibration): the
// command stops with the file named and a calibration already at --out (from
// an earlier run) is left byte for byte as it was.
TEST_F(Faults, CalibrateWriteFailureLeavesNoBadCalibration) {
  const fs::path out = Out("calib") / "refined.yaml";
  fs::create_directories(out.parent_path());
  const std::string earlier = ReadFileToString(kCalib);
  for (int allowed = 0; allowed < 3; ++allowed) {
    WriteText(out, earlier);
    const CommandResult run =
        Bipm(CalibrateArgs(traversal_, out), Concat("BIPM_FAIL_WRITES_AFTER=", allowed));
    EXPECT_EQ(run.rc, 1) << run.output;
    EXPECT_NE(run.output.find("write failed"), std::string::npos) << run.output;
    EXPECT_EQ(ReadFileToString(out), earlier) << "allowed writes " << allowed;
    ExpectNoHalfWrittenOutput(out.parent_path());
  }
  // Without the fault the same command writes a calibration that loads.
  const CommandResult run = Bipm(CalibrateArgs(traversal_, out));
  ASSERT_EQ(run.rc, 0) << run.output;
  EXPECT_NE(ReadFileToString(out), earlier);
  EXPECT_NO_THROW(LoadCalibration(out));
}

// --- eval -----------------------------------------------------------------------------

// A copy of the PyTorch fixtures' dataset and its trained generator
// (tests/infer, ctest fixture infer_torch); skipped without python3 torch.
class EvalFaults : public Faults {
 protected:
  void SetUp() override {
    Faults::SetUp();
    const char* dir = std::getenv("BIPM_INFER_FIXTURES");
    if (dir == nullptr || !fs::exists(fs::path(dir) / "OK")) {
      GTEST_SKIP() << "PyTorch fixtures absent (python3 torch/onnx missing, or run via ctest so "
                      "infer_torch_fixtures runs first)";
    }
    model_ = fs::path(dir) / "trained.onnx";
    dataset_ = Out("dataset");
    fs::copy(fs::path(dir) / "dataset", dataset_, fs::copy_options::recursive);
  }
  std::string EvalArgs(const fs::path& out) const {
    return Concat("eval --model ", Quote(model_), " --dataset ", Quote(dataset_),
                  " --split test --out ", Quote(out));
  }
  std::vector<fs::path> TestPairs(const std::string& folder) const {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(dataset_ / ("test_" + folder)))
      files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    return files;
  }
  fs::path model_, dataset_;
};

TEST_F(EvalFaults, TruncatedAndZeroBytePairImagesAreSkippedAndCounted) {
  const std::vector<fs::path> labels = TestPairs("B");
  const std::vector<fs::path> fronts = TestPairs("A");
  ASSERT_GE(labels.size(), 3u);
  WriteText(labels[0], ReadFileToString(labels[0]).substr(0, 100));
  WriteText(fronts[1], "");
  const CommandResult run = Bipm(EvalArgs(Out("eval")));
  EXPECT_EQ(run.rc, 0) << run.output;
  EXPECT_NE(run.output.find(Concat("evaluated ", labels.size() - 2, " pairs")), std::string::npos)
      << run.output;
  for (const fs::path& bad : {labels[0], fronts[1]}) {
    EXPECT_NE(run.output.find("skipping pair " + bad.stem().string()), std::string::npos)
        << run.output;
    EXPECT_NE(run.output.find(bad.string()), std::string::npos) << run.output;
    EXPECT_FALSE(fs::exists(Out("eval") / "pairs" / bad.filename()));
  }
  EXPECT_NE(ReadFileToString(Out("eval") / "summary.json").find("\"skipped\": 2"),
            std::string::npos);
  EXPECT_EQ(CountPngs(Out("eval") / "pairs"), static_cast<int>(labels.size()) - 2);
  ExpectNoHalfWrittenOutput(Out("eval"));
}

TEST_F(EvalFaults, UnwritableOutputStopsWithItsName) {
  WriteText(Out("a_file"), "x");
  const CommandResult run = Bipm(EvalArgs(Out("a_file") / "eval"));
  EXPECT_EQ(run.rc, 1) << run.output;
  EXPECT_NE(run.output.find(Out("a_file").string()), std::string::npos) << run.output;
}

TEST_F(EvalFaults, WriteFailureStopsCleanlyAndARerunCompletes) {
  // 2 writes per pair, then metrics.csv, bands.csv, summary.json, report.html.
  const int pairs = static_cast<int>(TestPairs("B").size());
  for (int allowed : {1, 2 * pairs + 1, 2 * pairs + 3}) {
    const fs::path out = Out(Concat("eval_", allowed));
    const CommandResult run = Bipm(EvalArgs(out), Concat("BIPM_FAIL_WRITES_AFTER=", allowed));
    EXPECT_EQ(run.rc, 1) << run.output;
    EXPECT_NE(run.output.find("write failed"), std::string::npos) << run.output;
    EXPECT_FALSE(fs::exists(out / "report.html")) << "allowed writes " << allowed;
    ExpectNoHalfWrittenOutput(out);
    const CommandResult again = Bipm(EvalArgs(out));
    EXPECT_EQ(again.rc, 0) << again.output;
    EXPECT_TRUE(fs::exists(out / "report.html"));
    EXPECT_EQ(CountPngs(out / "pairs"), pairs);
    ExpectNoHalfWrittenOutput(out);
  }
}

// --- two writers on one dataset -------------------------------------------------------

// While one `bipm pairs` is writing a dataset (stopped with SIGSTOP, so the
// timing cannot let it finish first), a second one on the same --out stops
// with exit status 1 naming the first one's pid, and touches nothing: the
// first one then completes to the same bytes as a run that was alone.
TEST_F(Faults, SecondPairsOnTheSameDatasetIsRefusedWhileTheFirstRuns) {
  const fs::path out = Out("pairs");
  const pid_t first = Spawn(PairsArgs(traversal_, out), Out("first.log"));
  ASSERT_GT(first, 0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  int status = 0;
  bool exited = false;
  while (CountFiles(out / ".items") < 2 && std::chrono::steady_clock::now() < deadline) {
    if (waitpid(first, &status, WNOHANG) == first) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_FALSE(exited) << "pairs finished before the second one could start";
  kill(first, SIGSTOP);
  const int items_before = CountFiles(out / ".items");
  const CommandResult second = Bipm(PairsArgs(traversal_, out));
  EXPECT_EQ(second.rc, 1) << second.output;
  EXPECT_NE(second.output.find("dataset is in use by another process"), std::string::npos)
      << second.output;
  EXPECT_NE(second.output.find(Concat("pid ", first, " on ")), std::string::npos) << second.output;
  EXPECT_NE(second.output.find((out / DatasetLock::kFileName).string()), std::string::npos);
  EXPECT_EQ(CountFiles(out / ".items"), items_before);
  kill(first, SIGCONT);
  ASSERT_EQ(waitpid(first, &status, 0), first);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << ReadFileToString(Out("first.log"));
  EXPECT_FALSE(fs::exists(out / DatasetLock::kFileName)) << "lock not released";
  ExpectNoHalfWrittenOutput(out);
  const CommandResult clean = Bipm(PairsArgs(traversal_, Out("clean")));
  EXPECT_EQ(clean.rc, 0) << clean.output;
  EXPECT_EQ(HashTree(out), HashTree(Out("clean")));
}

// A lock file whose process is gone (a crash, SIGKILL, a reboot) is stale:
// the next run takes it over, says so, and completes.
TEST_F(Faults, StaleLockOfADeadProcessIsTakenOver) {
  const fs::path out = Out("pairs");
  fs::create_directories(out);
  WriteText(out / DatasetLock::kFileName,
            "pid 2147483 on elsewhere since 2020-01-01T00:00:00Z (bipm pairs)\n");
  const CommandResult run = Bipm(PairsArgs(traversal_, out));
  EXPECT_EQ(run.rc, 0) << run.output;
  EXPECT_NE(run.output.find("taking over the stale dataset lock"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("pid 2147483"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(out / DatasetLock::kFileName));
  ExpectNoHalfWrittenOutput(out);
}

TEST(DatasetLockTest, SecondHolderIsRefusedUntilTheFirstReleases) {
  TempDir tmp;
  const fs::path lock = tmp.path() / DatasetLock::kFileName;
  {
    DatasetLock first(tmp.path(), "first");
    EXPECT_NE(ReadFileToString(lock).find(Concat("pid ", getpid(), " on ")), std::string::npos);
    try {
      DatasetLock second(tmp.path(), "second");
      FAIL() << "two holders";
    } catch (const Error& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(Concat("pid ", getpid())), std::string::npos) << message;
      EXPECT_NE(message.find("(first)"), std::string::npos) << message;
      EXPECT_NE(message.find(lock.string()), std::string::npos) << message;
    }
  }
  EXPECT_FALSE(fs::exists(lock));
  DatasetLock again(tmp.path(), "again");
  EXPECT_TRUE(fs::exists(lock));
}

// Shards of one dataset write side by side; the same shard twice, or an
// unsharded writer beside shards, is refused.
TEST(DatasetLockTest, ShardsShareTheDatasetButNotAShard) {
  TempDir tmp;
  {
    const DatasetWriter shard0(tmp.path(), ParseShard("0/2"));
    const DatasetWriter shard1(tmp.path(), ParseShard("1/2"));
    EXPECT_THROW(DatasetWriter(tmp.path(), ParseShard("1/2")), Error);
    try {
      DatasetWriter whole(tmp.path());
      FAIL() << "an unsharded writer beside shards";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("in use"), std::string::npos) << e.what();
    }
  }
  // All released: an unsharded writer (merge, say) gets it, and then no shard does.
  const DatasetWriter whole(tmp.path());
  EXPECT_THROW(DatasetWriter(tmp.path(), ParseShard("0/2")), Error);
}

// --- VO gap longer than the label window -------------------------------------------

// VO rows of frames 9..14 are missing, so the motion from frame 8 to 15
// (0.44 s) is unknown, and the label window (--max-seconds 0.25, 4 frames) is
// shorter than the gap. Labels before the gap are stitched from frames before
// it only (cut short where their window reaches into it), labels inside it are
// skipped as "label frame inside a VO chain break", labels from frame 15 on
// are whole again, and the run completes. --min-coverage 0 keeps every label
// that has a frame at all.
TEST_F(Faults, VoGapLongerThanTheLabelWindowCutsLabelsAtTheGap) {
  constexpr int kLastBefore = 8, kFirstAfter = 15, kWindow = 4;
  auto lines = Lines(traversal_ / "vo/vo.csv");
  ASSERT_EQ(lines.size(),
            static_cast<size_t>(kFrames));  // header + one row per frame after the first
  lines.erase(lines.begin() + kLastBefore + 1, lines.begin() + kFirstAfter);
  WriteLines(traversal_ / "vo/vo.csv", lines);
  const fs::path out = Out("pairs");
  const CommandResult run =
      Bipm(PairsArgs(traversal_, out) + " --max-seconds 0.25 --min-coverage 0");
  ASSERT_EQ(run.rc, 0) << run.output;
  EXPECT_NE(run.output.find("VO chain break"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find(Concat("skipped ", kFirstAfter - kLastBefore - 1,
                                   ": label frame inside a VO chain break")),
            std::string::npos)
      << run.output;
  ExpectNoHalfWrittenOutput(out);

  for (int i = 0; i < kFrames; ++i) {
    const PairRecord record = ParseRecordJson(
        ReadFileToString(out / ".items" / ("traversal_" + Frame(i) + ".json")), Frame(i));
    if (i > kLastBefore && i < kFirstAfter) {
      EXPECT_EQ(record.status, "skipped") << i;
      EXPECT_EQ(record.reason, "label frame inside a VO chain break") << i;
      continue;
    }
    ASSERT_EQ(record.status, "ok") << i << " " << record.reason;
    // The frames a label used, from its provenance map (offset j - i per cell).
    const fs::path provenance = out / (record.split + "_provenance") / (record.id + ".png");
    const cv::Mat offsets = cv::imread(provenance.string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(offsets.type(), CV_16UC1) << provenance;
    int newest = -1;
    for (int r = 0; r < offsets.rows; ++r) {
      for (int c = 0; c < offsets.cols; ++c) {
        const int offset = offsets.at<uint16_t>(r, c);
        if (offset != 65535) newest = std::max(newest, i + offset);
      }
    }
    ASSERT_GE(newest, i) << i;
    if (i <= kLastBefore) {
      EXPECT_LE(newest, kLastBefore) << "label " << i << " used a frame inside the gap";
      EXPECT_LE(record.frames_considered, kLastBefore - i + 1) << i;
    } else {
      EXPECT_LE(newest, std::min(kFrames - 1, i + kWindow)) << i;
    }
  }
  // A label whose window reaches into the gap still has frames before it.
  const PairRecord cut = ParseRecordJson(
      ReadFileToString(out / ".items" / ("traversal_" + Frame(kLastBefore - 2) + ".json")), "cut");
  EXPECT_GE(cut.frames_used, 1);
}

}  // namespace
}  // namespace bipm

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ::testing::AddGlobalTestEnvironment(new bipm::Traversal);
  return RUN_ALL_TESTS();
}
