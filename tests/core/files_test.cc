#include "core/files.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/hash.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(Files, AtomicWriteReplacesAndLeavesNoTemporary) {
  testing::TempDir dir;
  const auto path = dir.path() / "out.txt";
  WriteFileAtomic(path, std::string("first"));
  WriteFileAtomic(path, std::string("second"));
  EXPECT_EQ(ReadFileToString(path), "second");
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir.path())) {
    (void)entry;
    ++count;
  }
  EXPECT_EQ(count, 1);
}

TEST(Files, InjectedWriteFaultKeepsOldFile) {
  testing::TempDir dir;
  const auto path = dir.path() / "out.txt";
  WriteFileAtomic(path, std::string("old"));
  SetWriteFaultHook([](const fs::path&) { return false; });
  EXPECT_THROW(WriteFileAtomic(path, std::string("new")), Error);
  SetWriteFaultHook(nullptr);
  EXPECT_EQ(ReadFileToString(path), "old");
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir.path())) {
    (void)entry;
    ++count;
  }
  EXPECT_EQ(count, 1);
}

TEST(Files, MissingFileErrorNamesFile) {
  try {
    ReadFileToString("/nonexistent/dir/file.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/file.csv"), std::string::npos);
  }
}

TEST(Parse, StrictNumbers) {
  double d;
  int64_t i;
  EXPECT_TRUE(ParseDouble(" 1.5e3 ", &d));
  EXPECT_DOUBLE_EQ(d, 1500.0);
  EXPECT_FALSE(ParseDouble("nan", &d));
  EXPECT_FALSE(ParseDouble("inf", &d));
  EXPECT_FALSE(ParseDouble("1.5x", &d));
  EXPECT_FALSE(ParseDouble("", &d));
  EXPECT_TRUE(ParseInt64("1418381798086398", &i));
  EXPECT_EQ(i, 1418381798086398LL);
  EXPECT_FALSE(ParseInt64("14183.5", &i));
  EXPECT_FALSE(ParseInt64("99999999999999999999999", &i));
}

TEST(Hash, KnownFnvValue) {
  // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c (published test vector).
  EXPECT_EQ(HashHex("a"), "af63dc4c8601ec8c");
  EXPECT_EQ(Fnv1a64("", 0), 0xcbf29ce484222325ULL);
}

}  // namespace
}  // namespace bipm
