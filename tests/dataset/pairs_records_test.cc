// Unit tests of the pairs dataset's formats: splits, manifest records, the
// dataset writer (lib/dataset).
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <map>
#include <opencv2/core.hpp>
#include <set>

#include "core/error.h"
#include "core/files.h"
#include "dataset/dataset_writer.h"
#include "dataset/pairs_manifest.h"
#include "dataset/splits.h"
#include "robotcar/image.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(Splits, ParseAndValidate) {
  const auto splits = ParseSplits("train=0.8, test=0.2");
  ASSERT_EQ(splits.size(), 2u);
  EXPECT_EQ(splits[0].name, "train");
  EXPECT_DOUBLE_EQ(splits[1].fraction, 0.2);
  EXPECT_THROW(ParseSplits("train=0.8,test=0.3"), Error);
  EXPECT_THROW(ParseSplits("train=0.5,train=0.5"), Error);
  EXPECT_THROW(ParseSplits("Train=1"), Error);
  EXPECT_THROW(ParseSplits("train"), Error);
  EXPECT_THROW(ParseSplits("train=-1,test=2"), Error);
}

TEST(Splits, TilesAreDeterministicAndFractionsHold) {
  const auto splits = ParseSplits("train=0.8,test=0.2");
  std::map<std::string, int> counts;
  for (int x = 0; x < 100; ++x)
    for (int y = 0; y < 100; ++y) {
      TileKey tile{"utm30N", x, y};
      const std::string& s = SplitForTile(tile, splits, 0);
      EXPECT_EQ(s, SplitForTile(tile, splits, 0));
      ++counts[s];
    }
  EXPECT_NEAR(counts["train"] / 10000.0, 0.8, 0.02);
  EXPECT_NEAR(counts["test"] / 10000.0, 0.2, 0.02);
  // Another seed reshuffles the tiles.
  int changed = 0;
  for (int x = 0; x < 100; ++x)
    changed +=
        SplitForTile({"utm30N", x, 0}, splits, 0) != SplitForTile({"utm30N", x, 0}, splits, 7);
  EXPECT_GT(changed, 10);
}

TEST(Splits, UtmTileOfOxford) {
  // Oxford (51.7520 N, 1.2577 W) lies in UTM zone 30 north, easting ~ 620 km.
  const TileKey tile = UtmTile(51.7520, -1.2577, 100.0);
  EXPECT_EQ(tile.frame, "utm30N");
  EXPECT_NEAR(tile.x, 6202, 3);
  EXPECT_NEAR(tile.y, 57349, 3);
  // The same place from two traversals: the same tile.
  EXPECT_EQ(UtmTile(51.75201, -1.25771, 100.0).ToString(),
            UtmTile(51.75202, -1.25772, 100.0).ToString());
  EXPECT_EQ(LocalTile("a", 150.0, -20.0, 100.0).ToString(), "vo:a:1:-1");
}

PairRecord SampleRecord() {
  PairRecord r;
  r.id = "trav_1418381798000000";
  r.traversal = "trav";
  r.timestamp = 1418381798000000;
  r.frame_index = 4;
  r.split = "train";
  r.status = "ok";
  r.frames_considered = 20;
  r.frames_used = 18;
  r.coverage = 0.9123456789;
  r.mean_density = 3.25;
  r.has_position = true;
  r.latitude = 51.752524370123;
  r.longitude = -1.257754309;
  r.tile = "utm30N:6202:57349";
  r.hash = "abd1141e0feb9cc0";
  r.files = {"train_A/x.png", "train_B/x.png"};
  r.poses = "refined";
  r.refine_views = 17;
  r.refine_fallbacks = 1;
  r.refine_followed = 16;
  r.refine_significance = 42.5;
  r.refine_kept_vo = true;
  return r;
}

TEST(PairsManifest, RecordRoundTripIsByteStable) {
  const PairRecord r = SampleRecord();
  const std::string json = FormatRecordJson(r);
  const PairRecord back = ParseRecordJson(json, "test");
  EXPECT_EQ(FormatRecordJson(back), json);
  EXPECT_EQ(back.files, r.files);
  EXPECT_NEAR(back.coverage, 0.912346, 1e-9);
  EXPECT_EQ(back.refine_views, 17);
  EXPECT_EQ(back.refine_followed, 16);
  EXPECT_DOUBLE_EQ(back.refine_significance, 42.5);
  EXPECT_TRUE(back.refine_kept_vo);
  EXPECT_THROW(ParseRecordJson("[1, 2]", "x"), InputError);
  EXPECT_THROW(ParseRecordJson("{\"id\": \"a\"}", "x"), InputError);
  const std::string csv = FormatManifestCsv({back});
  EXPECT_NE(csv.find("trav_1418381798000000,trav,1418381798000000,train,ok,"), std::string::npos);
  const std::string geo = FormatGeoJson({back});
  EXPECT_NE(geo.find("[-1.257754309,51.752524370]"), std::string::npos);
  EXPECT_EQ(JsonEscape("a\"b\\c\n"), "a\\\"b\\\\c\\n");
}

TEST(DatasetWriter, CommitMarksCompletionAndTemporariesAreCleaned) {
  testing::TempDir dir;
  DatasetWriter writer(dir.path());
  PairRecord r = SampleRecord();
  r.files = {"train_A/" + r.id + ".png"};
  writer.WritePng(r.files[0], cv::Mat(16, 16, CV_8UC3, cv::Scalar(1, 2, 3)));
  EXPECT_FALSE(writer.ReadRecord(r.id).has_value());
  writer.Commit(r);
  ASSERT_TRUE(writer.ReadRecord(r.id).has_value());
  EXPECT_TRUE(writer.FilesPresent(*writer.ReadRecord(r.id)));
  EXPECT_EQ(writer.StoredIds(), std::vector<std::string>{r.id});
  // A killed run's temporary.
  WriteFileAtomic(dir.path() / "train_A" / ".x.png.tmp.123.4", std::string("junk"));
  EXPECT_EQ(writer.RemoveTemporaries(), 1);
  // A corrupt record counts as absent.
  WriteFileAtomic(writer.RecordPath("bad"), std::string("{not json"));
  EXPECT_FALSE(writer.ReadRecord("bad").has_value());
  writer.Remove(r);
  EXPECT_FALSE(fs::exists(dir.path() / r.files[0]));
  // Same pixels, same PNG bytes.
  const cv::Mat image(8, 8, CV_16UC1, cv::Scalar(513));
  EXPECT_EQ(EncodePng(image), EncodePng(image.clone()));
}

}  // namespace
}  // namespace bipm
