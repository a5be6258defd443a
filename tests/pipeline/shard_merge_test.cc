// `bipm pairs --shard K/N` + `bipm merge`, without Slurm: shards run in any
// order and re-run give, once merged, the bytes of one unsharded run; merge
// names exactly the shards that are missing, stale or incomplete.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "core/error.h"
#include "core/files.h"
#include "core/shard.h"
#include "dataset/pairs_manifest.h"
#include "pipeline/ipm.h"
#include "pipeline/ipm_shards.h"
#include "pipeline/merge.h"
#include "pipeline/pairs.h"
#include "pipeline/synth.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

const fs::path kCalib = fs::path(BIPM_SOURCE_DIR) / "calib/synth/test.yaml";
constexpr int kFrames = 20;
constexpr int kStride = 2;
constexpr int kShards = 3;
// Two traversals of kFrames frames, a label every kStride frames.
constexpr int kItems = 2 * kFrames / kStride;

std::set<std::string> StoredIds(const fs::path& dataset) {
  std::set<std::string> ids;
  for (const auto& entry : fs::directory_iterator(dataset / ".items"))
    ids.insert(entry.path().stem().string());
  return ids;
}

class ShardMergeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir("bipm_shard_merge");
    for (const char* name : {"drive_a", "drive_b"}) {
      SynthOptions synth = SynthPreset("test");
      synth.drive.frames = kFrames;
      synth.camera.supersample = 1;
      synth.seed = name[6] == 'a' ? 1 : 2;
      RunSynth(synth, dir_->path() / name);
    }
    // The reference: one unsharded run.
    RunPairs(Options(Out("single")));
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path Out(const std::string& name) { return dir_->path() / name; }
  static PairsOptions Options(const fs::path& out, int shard = -1) {
    PairsOptions options;
    options.traversals = {dir_->path() / "drive_a", dir_->path() / "drive_b"};
    options.calibration = kCalib;
    options.out = out;
    options.progress = false;
    options.stride = kStride;
    options.min_coverage = 0.05;
    options.splits = "train=0.5,test=0.5";
    options.tile_size = 5.0;
    if (shard >= 0) options.shard = ShardSpec{shard, kShards};
    return options;
  }
  static MergeSummary Merge(const fs::path& dataset, bool check_only = false) {
    MergeOptions options;
    options.dataset = dataset;
    options.check_only = check_only;
    return MergeStageShards(options);
  }
  static testing::TempDir* dir_;
};
testing::TempDir* ShardMergeTest::dir_ = nullptr;

TEST(ShardSpecTest, ParsesAndValidatesKOfN) {
  const ShardSpec s = ParseShard("2/5");
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 5);
  EXPECT_EQ(s.ToString(), "2/5");
  EXPECT_EQ(ParseShard("0/1").count, 1);
  for (const char* bad :
       {"5/5", "-1/3", "1/0", "a/b", "1", "1/2/3", "", " 1/2", "1/2 ", "1/+2", "0/100001"}) {
    EXPECT_THROW(ParseShard(bad), Error) << bad;
  }
  EXPECT_FALSE(ShardSpec().enabled());
  EXPECT_NO_THROW(ShardSpec().Validate("pairs"));
  EXPECT_THROW((ShardSpec{3, 3}.Validate("pairs")), Error);
}

TEST(ShardSpecTest, BlocksCoverTheListOnceInOrderAndBalanced) {
  for (size_t items : {0, 1, 2, 7, 20, 1000, 1001}) {
    for (int n : {1, 2, 3, 7, 64}) {
      size_t expected_begin = 0;
      for (int k = 0; k < n; ++k) {
        const ShardSpec spec{k, n};
        const auto [begin, end] = spec.Range(items);
        EXPECT_EQ(begin, expected_begin) << items << " " << k << "/" << n;
        EXPECT_LE(end - begin, items / n + 1);
        EXPECT_GE(end - begin, items / n);
        for (size_t p = begin; p < end; ++p) EXPECT_EQ(spec.OwnerOf(p, items), k);
        expected_begin = end;
      }
      EXPECT_EQ(expected_begin, items);
    }
  }
  EXPECT_EQ(ShardSpec().Range(9), (std::pair<size_t, size_t>(0, 9)));
}

TEST(ShardRecordTest, FormatParseRoundTripAndCutFileDetected) {
  PairsShardRecord r;
  r.shard = {1, 3};
  r.begin = 2;
  r.end = 4;
  r.total = 7;
  r.digest = "0123456789abcdef";
  r.items = {{"a_1", "h1"}, {"a_2", "h2"}};
  r.dataset_yaml_template = "x: 1\nend\n\ncalibration: |\n  y: 2\n";
  const std::string text = FormatShardRecord(r);
  const PairsShardRecord back = ParseShardRecord(text, "r.txt");
  EXPECT_EQ(FormatShardRecord(back), text);
  EXPECT_EQ(back.dataset_yaml_template, r.dataset_yaml_template);
  EXPECT_EQ(back.items, r.items);
  EXPECT_THROW(ParseShardRecord(text.substr(0, text.size() - 4), "r.txt"), InputError);
  EXPECT_THROW(ParseShardRecord(text.substr(0, text.size() / 2), "r.txt"), InputError);
  // A record of the line-based format of older versions: re-run the shard.
  try {
    ParseShardRecord("bipm-pairs-shard 1\nshard 1 3\nrange 2 4 7\n", "r.txt");
    ADD_FAILURE() << "an older record parsed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("re-run this shard"), std::string::npos) << e.what();
  }
}

TEST_F(ShardMergeTest, ShardsInAnyOrderWithAReRunMergeToTheSingleRunBytes) {
  const fs::path single = Out("single");
  ASSERT_TRUE(fs::exists(single / "manifest.csv"));
  const fs::path sharded = Out("sharded");
  // Shuffled order; after each shard only its own items and record exist.
  std::set<std::string> expected_ids;
  int64_t items = 0;
  for (int k : {2, 0}) {
    const PairsSummary summary = RunPairs(Options(sharded, k));
    EXPECT_EQ(summary.total_items, kItems);
    EXPECT_EQ(summary.items, static_cast<int64_t>(ShardSpec{k, kShards}.Range(kItems).second -
                                                  ShardSpec{k, kShards}.Range(kItems).first));
    items += summary.items;
    EXPECT_FALSE(fs::exists(sharded / "manifest.csv"));
    EXPECT_FALSE(fs::exists(sharded / "dataset.yaml"));
    EXPECT_TRUE(fs::exists(sharded / ShardRecordName({k, kShards})));
  }
  EXPECT_EQ(static_cast<int64_t>(StoredIds(sharded).size()), items);
  // Merge before shard 1 ran: incomplete, exactly shard 1 to resubmit, nothing written.
  MergeSummary merge = Merge(sharded);
  EXPECT_FALSE(merge.complete);
  EXPECT_FALSE(merge.written);
  EXPECT_EQ(merge.resubmit, std::vector<int>{1}) << merge.ToString();
  EXPECT_NE(merge.ToString().find("--array=1 "), std::string::npos) << merge.ToString();
  EXPECT_FALSE(fs::exists(sharded / "manifest.csv"));

  RunPairs(Options(sharded, 1));
  // A re-run (a requeued job) keeps every item and writes the same record.
  const std::string record = ReadFileToString(sharded / ShardRecordName({1, kShards}));
  const PairsSummary rerun = RunPairs(Options(sharded, 1));
  EXPECT_EQ(rerun.kept, rerun.items) << rerun.ToString();
  EXPECT_EQ(ReadFileToString(sharded / ShardRecordName({1, kShards})), record);

  merge = Merge(sharded, /*check_only=*/true);
  EXPECT_TRUE(merge.complete) << merge.ToString();
  EXPECT_FALSE(fs::exists(sharded / "manifest.csv"));
  merge = Merge(sharded);
  ASSERT_TRUE(merge.complete) << merge.ToString();
  EXPECT_TRUE(merge.written);
  EXPECT_EQ(merge.items, kItems);
  EXPECT_EQ(merge.shards, kShards);
  testing::ExpectSameTree(single, sharded);
  // Merged: nothing left to merge.
  EXPECT_THROW(Merge(sharded), Error);
}

TEST_F(ShardMergeTest, ShardBoundaryLabelsReadTheFramesOfTheNextBlock) {
  // The last label of shard 0 stitches frames whose labels belong to shard 1:
  // its record (candidates, hash) is the single run's.
  const fs::path dataset = Out("boundary");
  RunPairs(Options(dataset, 0));
  const auto [begin, end] = ShardSpec{0, kShards}.Range(kItems);
  const std::set<std::string> ids = StoredIds(dataset);
  ASSERT_EQ(ids.size(), end - begin);
  const std::string last = *ids.rbegin();
  const PairRecord mine =
      ParseRecordJson(ReadFileToString(dataset / ".items" / (last + ".json")), last);
  const PairRecord single =
      ParseRecordJson(ReadFileToString(Out("single") / ".items" / (last + ".json")), last);
  EXPECT_GT(mine.frames_considered, kStride) << "the boundary label should see future frames";
  EXPECT_EQ(FormatRecordJson(mine), FormatRecordJson(single));
}

TEST_F(ShardMergeTest, MergeNamesMissingStaleAndIncompleteShards) {
  const fs::path dataset = Out("faults");
  for (int k = 0; k < kShards; ++k) RunPairs(Options(dataset, k));
  // Shard 0: an item's record lost; shard 1: an image lost; shard 2 run
  // again with other options (its record no longer matches the others').
  const auto [b0, e0] = ShardSpec{0, kShards}.Range(kItems);
  const std::set<std::string> stored = StoredIds(dataset);
  const std::vector<std::string> ids(stored.begin(), stored.end());
  ASSERT_EQ(ids.size(), static_cast<size_t>(kItems));
  fs::remove(dataset / ".items" / (ids[b0] + ".json"));
  const auto [b1, e1] = ShardSpec{1, kShards}.Range(kItems);
  std::string damaged;
  for (size_t i = b1; i < e1 && damaged.empty(); ++i) {
    const PairRecord r =
        ParseRecordJson(ReadFileToString(dataset / ".items" / (ids[i] + ".json")), ids[i]);
    if (!r.files.empty()) damaged = r.files.front();
  }
  ASSERT_FALSE(damaged.empty());
  fs::remove(dataset / damaged);
  PairsOptions other = Options(dataset, 2);
  other.max_frames = 7;
  RunPairs(other);
  MergeSummary merge = Merge(dataset);
  EXPECT_FALSE(merge.complete);
  EXPECT_EQ(merge.resubmit, (std::vector<int>{0, 1, 2})) << merge.ToString();
  const std::string report = merge.ToString();
  EXPECT_NE(report.find("shard 0/3: 1 items not committed"), std::string::npos) << report;
  EXPECT_NE(report.find("shard 1/3: 1 items with files missing"), std::string::npos) << report;
  EXPECT_NE(report.find("shard 2/3: made from other inputs or options"), std::string::npos)
      << report;
  EXPECT_NE(report.find("--array=0-2 "), std::string::npos) << report;
  // Resubmitting exactly those shards completes the dataset.
  for (int k : merge.resubmit) RunPairs(Options(dataset, k));
  merge = Merge(dataset);
  ASSERT_TRUE(merge.complete) << merge.ToString();
  testing::ExpectSameTree(Out("single"), dataset);
}

TEST_F(ShardMergeTest, MergeRemovesItemsOfAnOlderWorkListLikeASingleRun) {
  // Datasets first built with stride 1: items at odd frames are stale later.
  const fs::path single = Out("stale_single");
  const fs::path sharded = Out("stale_sharded");
  PairsOptions dense = Options(single);
  dense.stride = 1;
  dense.max_frames = 2;  // quick: only the stale ids matter
  RunPairs(dense);
  fs::copy(single, sharded, fs::copy_options::recursive);
  const PairsSummary again = RunPairs(Options(single));
  EXPECT_GT(again.removed_stale, 0);
  for (int k : {1, 2, 0}) RunPairs(Options(sharded, k));
  // The shards left the other shards' and the stale items alone.
  EXPECT_GT(StoredIds(sharded).size(), static_cast<size_t>(kItems));
  const MergeSummary merge = Merge(sharded);
  ASSERT_TRUE(merge.complete) << merge.ToString();
  EXPECT_EQ(merge.finalize.removed_stale, again.removed_stale);
  testing::ExpectSameTree(single, sharded);
}

TEST_F(ShardMergeTest, MergeCommandExitCodeAndShardOptionErrors) {
  const std::string exe = testing::BipmExecutable();
  const fs::path dataset = Out("cli");
  const std::string base =
      Concat(exe, " pairs ", (dir_->path() / "drive_a").string(), " ",
             (dir_->path() / "drive_b").string(), " --calib ", kCalib.string(),
             " --no-progress --stride 2 --min-coverage 0.05 --splits train=0.5,test=0.5 "
             "--tile-size 5 --out ",
             dataset.string());
  std::string log;
  ASSERT_EQ(testing::RunCommand(base + " --shard 0/3", &log), 0) << log;
  ASSERT_EQ(testing::RunCommand(base + " --shard 2/3", &log), 0) << log;
  EXPECT_NE(testing::RunCommand(base + " --shard 3/3", &log), 0);
  EXPECT_NE(log.find("0 <= K < N"), std::string::npos) << log;
  EXPECT_NE(testing::RunCommand(base + " --shard x", &log), 0);
  EXPECT_NE(log.find("expected K/N"), std::string::npos) << log;
  EXPECT_EQ(testing::RunCommand(Concat(exe, " merge ", dataset.string()), &log), 3) << log;
  EXPECT_NE(log.find("resubmit shards 1 of 3"), std::string::npos) << log;
  ASSERT_EQ(testing::RunCommand(base + " --shard 1/3 --threads 1", &log), 0) << log;
  ASSERT_EQ(testing::RunCommand(Concat(exe, " merge ", dataset.string()), &log), 0) << log;
  testing::ExpectSameTree(Out("single"), dataset);
}

TEST_F(ShardMergeTest, IpmShardsMergeToTheSingleRunBytes) {
  IpmOptions options;
  options.traversal = dir_->path() / "drive_a";
  options.calibration = kCalib;
  options.progress = false;
  options.every = 3;  // 7 of the 20 frames: blocks of 2, 2 and 3
  options.out = Out("ipm_single");
  const IpmSummary single = RunIpm(options);
  ASSERT_EQ(single.frames_written, 7);
  options.out = Out("ipm_sharded");
  int frames = 0;
  for (int k : {1, 2}) {
    options.shard = ShardSpec{k, kShards};
    const IpmSummary shard = RunIpm(options);
    EXPECT_EQ(shard.frames_selected, 7);
    frames += shard.frames_written;
  }
  EXPECT_FALSE(fs::exists(Out("ipm_sharded") / "homographies.csv"));
  EXPECT_FALSE(fs::exists(Out("ipm_sharded") / "density.png")) << "only shard 0 writes it";
  MergeSummary merge = Merge(Out("ipm_sharded"));
  EXPECT_EQ(merge.kind, "ipm");
  EXPECT_FALSE(merge.complete);
  EXPECT_EQ(merge.resubmit, std::vector<int>{0}) << merge.ToString();
  options.shard = ShardSpec{0, kShards};
  frames += RunIpm(options).frames_written;
  EXPECT_EQ(frames, 7);
  // An image lost after the shard finished: merge names its shard.
  const fs::path lost = Out("ipm_sharded") / ".shards/2-of-3.txt";
  const IpmShardRecord record = ParseIpmShardRecord(ReadFileToString(lost), lost.string());
  ASSERT_FALSE(record.rows.empty());
  const std::string ts = record.rows.front().substr(0, record.rows.front().find(','));
  ASSERT_TRUE(fs::remove(Out("ipm_sharded") / "mask" / (ts + ".png"))) << ts;
  merge = Merge(Out("ipm_sharded"));
  EXPECT_EQ(merge.resubmit, std::vector<int>{2}) << merge.ToString();
  EXPECT_NE(merge.ToString().find("shard 2/3: 1 files missing (first: mask/" + ts + ".png)"),
            std::string::npos)
      << merge.ToString();
  options.shard = ShardSpec{2, kShards};
  RunIpm(options);
  merge = Merge(Out("ipm_sharded"));
  ASSERT_TRUE(merge.complete) << merge.ToString();
  EXPECT_EQ(merge.items, 7);
  testing::ExpectSameTree(Out("ipm_single"), Out("ipm_sharded"));
}

}  // namespace
}  // namespace bipm
