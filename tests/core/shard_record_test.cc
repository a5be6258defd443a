// The shard record of every stage (core/shard.h): its YAML round trip, the
// parser's errors, and the block check `bipm merge` starts with.
#include <gtest/gtest.h>

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/files.h"
#include "core/shard.h"
#include "testing/test_util.h"

namespace bipm {
namespace shard_record_test {

ShardRecord Record(int k, int n, int64_t items, const std::string& digest = "00ff00ff00ff00ff") {
  ShardRecord r;
  r.stage = "ipm";
  r.shard = ShardSpec{k, n};
  r.digest = digest;
  const auto [begin, end] = r.shard.Range(static_cast<size_t>(items));
  r.begin = static_cast<int64_t>(begin);
  r.end = static_cast<int64_t>(end);
  r.items = items;
  r.files = {Concat("out/", k, ".png")};
  r.payload["rows"].push_back("1,2,3");
  return r;
}

// Writes the records and their files into `dir`; returns K -> record path.
std::map<int, fs::path> Write(const fs::path& dir, const std::vector<ShardRecord>& records) {
  std::map<int, fs::path> paths;
  for (const ShardRecord& r : records) {
    for (const std::string& file : r.files) {
      CreateDirectories((dir / file).parent_path());
      WriteFileAtomic(dir / file, std::string("png"));
    }
    WriteShardRecord(dir, r);
    paths[r.shard.index] = dir / ShardRecordName(r.shard);
  }
  return paths;
}

TEST(ShardRecord, RoundTripKeepsEveryFieldAndThePayloadExactly) {
  ShardRecord r = Record(1, 3, 7);
  r.stage = "pairs";
  r.files = {"a b/c.png", "ü/#x: y.png", "- z"};
  // Texts a stage stores (a dataset.yaml template): quotes, colons, blank,
  // indented and trailing-space lines, no final newline or several.
  const std::vector<std::string> texts = {"x: 1\nend\n\ncalibration: |\n  y: 2\n",
                                          "  lead\ttab \"q\" 'a' \\ #c\n\n\n",
                                          "no newline ",
                                          "",
                                          "null",
                                          "~",
                                          "123",
                                          "- item",
                                          "{{bipm:pairs:train}}"};
  for (const std::string& text : texts) r.payload["texts"].push_back(text);
  r.payload["number"] = 5;
  const std::string yaml = r.ToYaml();
  const ShardRecord back = ShardRecord::Parse(yaml, "r.txt");
  EXPECT_EQ(back.stage, "pairs");
  EXPECT_EQ(back.shard.index, 1);
  EXPECT_EQ(back.shard.count, 3);
  EXPECT_EQ(back.digest, r.digest);
  EXPECT_EQ(back.begin, 2);
  EXPECT_EQ(back.end, 4);
  EXPECT_EQ(back.items, 7);
  EXPECT_EQ(back.files, r.files);
  EXPECT_EQ(back.payload["texts"].as<std::vector<std::string>>(), texts) << yaml;
  EXPECT_EQ(back.payload["number"].as<int>(), 5);
  EXPECT_EQ(back.ToYaml(), yaml);
}

// The InputError message of parsing `text`, "" when it parses.
std::string ParseError(const std::string& text) {
  try {
    ShardRecord::Parse(text, "dir/.shards/1-of-3.txt");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ShardRecord, ParserErrorsNameTheFileAndWhat) {
  const std::string good = Record(1, 3, 7).ToYaml();
  ASSERT_EQ(ParseError(good), "");
  const auto expect = [](const std::string& text, const std::string& what) {
    const std::string error = ParseError(text);
    EXPECT_NE(error.find("dir/.shards/1-of-3.txt"), std::string::npos) << error;
    EXPECT_NE(error.find(what), std::string::npos) << error;
  };
  // A cut file: the last key is "complete".
  expect(good.substr(0, good.find("complete:")), "cut short");
  expect(good.substr(0, good.size() / 2), "");
  EXPECT_NE(ParseError(good.substr(0, good.size() / 2)), "");
  expect("", "not a shard record");
  expect("[1, 2", "not a shard record");
  expect("just text", "not a shard record");
  // Records of older versions: refused, asking for the shard to be re-run.
  expect("bipm-pairs-shard 1\nshard 1 3\nrange 2 4 7\n", "older bipm version");
  expect("bipm-eval-shard 1\nshard 1 3\n", "re-run this shard");
  std::string other = good;
  other.replace(other.find("bipm-shard-record 2"), 19, "bipm-shard-record 9");
  expect(other, "re-run this shard");
  std::string bad = good;
  bad.replace(bad.find("range: ["), 8, "range: [x, ");
  expect(bad, "bad 'range'");
  bad = good;
  bad.replace(bad.find("range: [2"), 9, "range: [6");
  expect(bad, "is not a block of 7 items");
  bad = good;
  bad.replace(bad.find("shard: [1"), 9, "shard: [4");
  expect(bad, "is not a shard K/N");
  bad = good;
  bad.replace(bad.find("stage:"), 6, "stagex:");
  expect(bad, "without 'stage'");
}

TEST(ShardBlock, CompleteBlocksPassAndTheRecordsComeBack) {
  testing::TempDir dir;
  const auto paths = Write(dir.path(), {Record(0, 3, 7), Record(1, 3, 7), Record(2, 3, 7)});
  std::vector<std::optional<ShardRecord>> records;
  const ShardMergeResult result = CheckShardBlock(dir.path(), 3, paths, "ipm", &records);
  EXPECT_TRUE(result.resubmit.empty());
  EXPECT_TRUE(result.problems.empty());
  EXPECT_EQ(result.items, 7);
  EXPECT_FALSE(result.complete) << "the stage's merger decides";
  ASSERT_EQ(records.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    ASSERT_TRUE(records[k]);
    EXPECT_EQ(records[k]->shard.index, k);
    EXPECT_EQ(records[k]->payload["rows"][0].as<std::string>(), "1,2,3");
  }
  EXPECT_EQ(ShardRecordsStage(paths), "ipm");
}

TEST(ShardBlock, MissingMismatchedMisplacedAndIncompleteShardsAreResubmitted) {
  testing::TempDir dir;
  std::vector<ShardRecord> shards;
  for (int k = 0; k < 6; ++k) shards.push_back(Record(k, 6, 20));
  shards[1].digest = "1111111111111111";  // another run's
  shards[3].begin += 1;                   // a gap after shard 2 and an overlap
  shards[4].end -= 1;                     // a gap before shard 5
  shards.erase(shards.begin() + 5);       // shard 5 never ran
  auto paths = Write(dir.path(), shards);
  fs::remove(dir.path() / "out/2.png");  // a file lost after shard 2 finished
  std::vector<std::optional<ShardRecord>> records;
  ShardMergeResult result = CheckShardBlock(dir.path(), 6, paths, "ipm", &records);
  EXPECT_EQ(result.resubmit, (std::vector<int>{1, 2, 3, 4, 5}));
  EXPECT_EQ(result.items, 20);
  ASSERT_EQ(result.problems.size(), 5u);
  std::string all;
  for (const auto& p : result.problems) all += p + "\n";
  EXPECT_NE(all.find("shard 5/6: no shard record (not run, still running, or failed)"),
            std::string::npos)
      << all;
  EXPECT_NE(all.find("shard 1/6: made from other inputs or options (work list 1111111111111111"),
            std::string::npos)
      << all;
  EXPECT_NE(all.find("shard 2/6: 1 files missing (first: out/2.png)"), std::string::npos) << all;
  EXPECT_NE(all.find("shard 3/6: range [11, 13) of 20 items is not the block [10, 13)"),
            std::string::npos)
      << all;
  EXPECT_NE(all.find("shard 4/6: range [13, 15) of 20 items is not the block [13, 16)"),
            std::string::npos)
      << all;
  EXPECT_TRUE(records[0]);
  for (int k = 1; k < 6; ++k) EXPECT_FALSE(records[k]) << k;
  // A stage's own check adds to the same list, sorted, each shard once.
  result.Fail(0, 6, "stage problem");
  result.Fail(3, 6, "another");
  EXPECT_EQ(result.resubmit, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(result.problems.back(), "shard 3/6: another");
}

TEST(ShardBlock, RecordsOfAnotherStageShardOrVersionAreRefused) {
  testing::TempDir dir;
  std::vector<ShardRecord> shards = {Record(0, 3, 7), Record(1, 3, 7), Record(2, 3, 7)};
  shards[1].stage = "eval";
  auto paths = Write(dir.path(), shards);
  paths[2] = paths[0];  // shard 0's record under shard 2's name
  WriteFileAtomic(dir.path() / ".shards/old.txt", std::string("bipm-ipm-shard 1\nshard 0 3\n"));
  paths[0] = dir.path() / ".shards/old.txt";
  std::vector<std::optional<ShardRecord>> records;
  const ShardMergeResult result = CheckShardBlock(dir.path(), 3, paths, "ipm", &records);
  EXPECT_EQ(result.resubmit, (std::vector<int>{0, 1, 2}));
  ASSERT_EQ(result.problems.size(), 3u);
  EXPECT_NE(result.problems[0].find("older bipm version"), std::string::npos);
  EXPECT_NE(result.problems[1].find("a shard record of eval, not of ipm"), std::string::npos);
  EXPECT_NE(result.problems[2].find("record names another shard (0/3)"), std::string::npos);
  // Without a readable record the older record's first line names the stage.
  EXPECT_EQ(ShardRecordsStage({{0, dir.path() / ".shards/old.txt"}}), "ipm");
  EXPECT_EQ(ShardRecordsStage({}), "");
}

}  // namespace shard_record_test
}  // namespace bipm
