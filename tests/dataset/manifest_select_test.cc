#include "dataset/manifest_select.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <set>

#include "core/error.h"
#include "core/files.h"
#include "testing/option_fields_testing.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::WriteText;

using testing::TempDir;

// An independent reading of the SDK tags files: every "- name" line is one
// tag. No YAML library involved, so it cross-checks the yaml-cpp reader.
std::set<std::string> LineTags(const fs::path& file) {
  std::ifstream in(file);
  std::set<std::string> tags;
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.rfind("- ", 0) == 0) tags.insert(line.substr(2));
  }
  return tags;
}

struct IndependentCounts {
  int files = 0;
  std::vector<std::string> overcast;
  std::vector<std::string> night;
};

IndependentCounts CountByLines(const fs::path& tags_dir) {
  IndependentCounts counts;
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(tags_dir)) {
    if (entry.path().extension() == ".yaml") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    ++counts.files;
    const auto tags = LineTags(file);
    const bool alternate = std::any_of(tags.begin(), tags.end(), [](const std::string& tag) {
      return tag.rfind("alternate-route", 0) == 0;
    });
    if (tags.count("overcast") && !tags.count("rain") && !tags.count("partial") && !alternate) {
      counts.overcast.push_back(file.stem().string());
    }
    if (tags.count("night") && !tags.count("partial")) counts.night.push_back(file.stem().string());
  }
  return counts;
}

std::vector<std::string> Names(const Selection& selection) {
  std::vector<std::string> names;
  for (const auto& traversal : selection.traversals) names.push_back(traversal.traversal);
  return names;
}

TEST(ManifestSelect, RealSdkTagsMatchIndependentCount) {
  const auto sdk = testing::SdkReferenceDir();
  if (!sdk || !fs::is_directory(*sdk / "tags")) GTEST_SKIP() << "../shared SDK tags absent";
  const fs::path tags_dir = *sdk / "tags";
  const IndependentCounts expected = CountByLines(tags_dir);
  ASSERT_GT(expected.files, 100);
  ASSERT_FALSE(expected.overcast.empty());
  ASSERT_FALSE(expected.night.empty());

  const auto all = ReadTagsDirectory(tags_dir);
  ASSERT_EQ(static_cast<int>(all.size()), expected.files);
  for (const auto& traversal : all) {
    const auto line_tags = LineTags(tags_dir / (traversal.traversal + ".yaml"));
    EXPECT_EQ(std::set<std::string>(traversal.tags.begin(), traversal.tags.end()), line_tags)
        << traversal.traversal;
  }

  SelectOptions overcast;
  overcast.tags_dir = tags_dir;
  overcast.include = {"overcast"};
  overcast.exclude = {"rain", "partial", "alternate-route*"};
  overcast.Validate();
  EXPECT_EQ(Names(SelectTraversals(all, overcast)), expected.overcast);

  SelectOptions night;
  night.tags_dir = tags_dir;
  night.include = {"night"};
  night.exclude = {"partial"};
  night.Validate();
  EXPECT_EQ(Names(SelectTraversals(all, night)), expected.night);
}

TEST(ManifestSelect, CheckedInTablesAreUpToDate) {
  const auto sdk = testing::SdkReferenceDir();
  if (!sdk || !fs::is_directory(*sdk / "tags")) GTEST_SKIP() << "../shared SDK tags absent";
  const fs::path manifest_dir = fs::path(BIPM_SOURCE_DIR) / "data_manifest";
  const IndependentCounts expected = CountByLines(*sdk / "tags");
  auto names_in = [](const fs::path& file) {
    return ReadTraversalList(file).names;  // file order
  };
  EXPECT_EQ(names_in(manifest_dir / "overcast.csv"), expected.overcast);
  EXPECT_EQ(names_in(manifest_dir / "night.csv"), expected.night);
  EXPECT_EQ(static_cast<int>(names_in(manifest_dir / "traversals.csv").size()), expected.files);
}

class SmallTags : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = temp_.path() / "tags";
    fs::create_directories(dir_);
    WriteText(dir_ / "a.yaml", "- overcast\n- roadworks\n");
    WriteText(dir_ / "b.yaml", "- overcast\n- rain\n");
    WriteText(dir_ / "c.yaml", "- overcast\n- alternate-route134\n");
    WriteText(dir_ / "d.yaml", "- night\n");
    WriteText(dir_ / "e.yaml", "- night\n- partial");  // no final newline, like the SDK
    WriteText(dir_ / "f.yaml", "");                    // a traversal without tags
    WriteText(dir_ / "g.yaml", "[overcast, dusk]\n");  // flow style is YAML too
    WriteText(dir_ / "notes.txt", "- overcast\n");     // not a tags file
  }
  TempDir temp_;
  fs::path dir_;
};

TEST_F(SmallTags, SelectsByIncludeAndExclude) {
  const auto all = ReadTagsDirectory(dir_);
  ASSERT_EQ(all.size(), 7u);
  EXPECT_TRUE(all[5].tags.empty());
  EXPECT_EQ(all[6].tags, (std::vector<std::string>{"overcast", "dusk"}));

  SelectOptions options;
  options.tags_dir = dir_;
  options.include = {"overcast"};
  options.exclude = {"rain", "partial", "alternate-route*"};
  const Selection overcast = SelectTraversals(all, options);
  EXPECT_EQ(Names(overcast), (std::vector<std::string>{"a", "g"}));
  EXPECT_EQ(overcast.traversals[0].reason,
            "tags: overcast; none of: rain,partial,alternate-route*");

  // Without the '*', the exact name does not exclude the suffixed tag.
  options.exclude = {"rain", "partial", "alternate-route"};
  EXPECT_EQ(Names(SelectTraversals(all, options)), (std::vector<std::string>{"a", "c", "g"}));

  options.include = {"night"};
  options.exclude = {"partial"};
  EXPECT_EQ(Names(SelectTraversals(all, options)), (std::vector<std::string>{"d"}));

  options.include = {"overcast", "roadworks"};
  options.exclude = {};
  const Selection both = SelectTraversals(all, options);
  EXPECT_EQ(Names(both), (std::vector<std::string>{"a"}));
  EXPECT_EQ(both.traversals[0].reason, "tags: overcast,roadworks");

  options.include = {};
  EXPECT_EQ(SelectTraversals(all, options).traversals.size(), 7u);
}

TEST_F(SmallTags, WritesCsvThatReadsBack) {
  SelectOptions options;
  options.tags_dir = dir_;
  options.include = {"overcast"};
  options.exclude = {"rain", "partial"};
  options.name = "mine";
  options.out = temp_.path() / "out" / "mine.csv";
  const std::string text = RunManifestSelect(options);
  EXPECT_EQ(ReadFileToString(options.out), text);
  EXPECT_NE(text.find("# command: bipm manifest select --tags-dir " + dir_.string() +
                      " --include overcast --exclude rain,partial --name mine\n"),
            std::string::npos);
  EXPECT_NE(text.find("\ntraversal,reason\na,\"tags: overcast; none of: rain,partial\"\n"),
            std::string::npos)
      << text;

  std::string hash;
  const auto paths = ResolveTraversalList(options.out, "/data/robotcar", &hash);
  EXPECT_EQ(paths,
            (std::vector<fs::path>{"/data/robotcar/a", "/data/robotcar/c", "/data/robotcar/g"}));
  EXPECT_EQ(hash.size(), 16u);

  // Same input, same bytes; a tags change shows in the recorded hash.
  EXPECT_EQ(RunManifestSelect(options), text);
  WriteText(dir_ / "h.yaml", "- sun\n");
  const std::string changed = RunManifestSelect(options);
  EXPECT_NE(changed, text);
  std::string changed_hash;
  ResolveTraversalList(options.out, "/r", &changed_hash);
  EXPECT_NE(changed_hash, hash);

  options.table = true;
  const std::string table = RunManifestSelect(options);
  EXPECT_NE(table.find("\ntraversal,tags\na,overcast;roadworks\n"), std::string::npos) << table;
}

TEST_F(SmallTags, MalformedYamlNamesTheFile) {
  const char* bad[] = {
      "- overcast\n  - night: [\n", "key: value\n", "- [nested]\n", "- two words\n", "- a,b\n",
      "[[[[[[[[[[[[[[[[[[[[\n"};
  for (const char* text : bad) {
    TempDir temp;
    WriteText(temp.path() / "2014-01-01-00-00-00.yaml", text);
    try {
      ReadTagsDirectory(temp.path());
      ADD_FAILURE() << "accepted: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("2014-01-01-00-00-00.yaml"), std::string::npos)
          << e.what();
    }
  }
  TempDir empty;
  EXPECT_THROW(ReadTagsDirectory(empty.path()), Error);
  EXPECT_THROW(ReadTagsDirectory(empty.path() / "missing"), Error);
}

TEST(ManifestSelect, ValidateRefusesBadPatterns) {
  SelectOptions options;
  EXPECT_THROW(options.Validate(), Error);  // no tags dir
  options.tags_dir = "tags";
  options.Validate();
  for (const std::vector<std::string>& include :
       std::vector<std::vector<std::string>>{{""}, {"a b"}, {"*"}, {"a*b"}, {"a,b"}}) {
    options.include = include;
    EXPECT_THROW(options.Validate(), Error) << include[0];
  }
  options.include = {"overcast"};
  options.exclude = {"over*"};
  EXPECT_THROW(options.Validate(), Error);
  options.exclude = {"rain"};
  options.name = "bad name";
  EXPECT_THROW(options.Validate(), Error);
}

SelectOptions ValidSelect() {
  SelectOptions o;
  o.tags_dir = "tags";
  return o;
}

TEST(SelectOptions, EveryFieldDefinedOnceAndTheCommandLineRecordsAllButOut) {
  testing::ExpectEveryFieldDefinedOnce(ValidSelect(), {{"name", "overcast"}});
  // The file's command line is the recorded fields: a change shows there
  // exactly when the field is not kRun (out: where the file goes).
  const SelectOptions base = ValidSelect();
  const int n = [&] {
    int count = 0;
    SelectOptions o = base;
    o.VisitFields([&](const auto&) { ++count; });
    return count;
  }();
  for (int k = 0; k < n; ++k) {
    SelectOptions o = base;
    int index = 0;
    bool run = false;
    o.VisitFields([&](const auto& f) {
      if (index++ != k) return;
      testing::Mutate(f, {{"name", "overcast"}});
      run = f.role == FieldRole::kRun;
    });
    EXPECT_EQ(o.CommandLine() != base.CommandLine(), !run) << k;
  }
}

TEST(SelectOptions, CommandLineQuotesForTheShellAndKeepsItsBytes) {
  SelectOptions o = ValidSelect();
  EXPECT_EQ(o.CommandLine(), "bipm manifest select --tags-dir tags --name selection");
  o.tags_dir = "my tags";
  o.include = {"overcast"};
  o.exclude = {"rain", "partial", "alternate-route*"};
  o.table = true;
  o.name = "overcast";
  o.out = "overcast.csv";
  // As data_manifest/overcast.csv records it (the field order is the file's).
  EXPECT_EQ(o.CommandLine(),
            "bipm manifest select --tags-dir 'my tags' --include overcast "
            "--exclude 'rain,partial,alternate-route*' --table --name overcast");
}

TEST(SelectOptions, ValidateNamesTheOption) {
  SelectOptions o;
  testing::ExpectError(o, "manifest select: --tags-dir is required");
  o = ValidSelect();
  o.include = {"a b"};
  testing::ExpectError(o, "manifest select: --include: bad tag 'a b'");
  o = ValidSelect();
  o.exclude = {""};
  testing::ExpectError(o, "manifest select: --exclude: empty tag");
  o = ValidSelect();
  o.name = "bad name";
  testing::ExpectError(o, "manifest select: --name: bad name 'bad name'");
  o = ValidSelect();
  o.include = {"overcast"};
  o.exclude = {"over*"};
  testing::ExpectError(o, "tag 'overcast' is both included and excluded ('over*')");
}

TEST(ManifestSelect, TagMatching) {
  EXPECT_TRUE(TagMatches("rain", "rain"));
  EXPECT_FALSE(TagMatches("rain", "rainy"));
  EXPECT_TRUE(TagMatches("alternate-route*", "alternate-route"));
  EXPECT_TRUE(TagMatches("alternate-route*", "alternate-route134"));
  EXPECT_FALSE(TagMatches("alternate-route*", "alternate"));
  EXPECT_FALSE(TagMatches("Rain", "rain"));
}

TEST(TraversalList, ReadsPlainAndCsvLists) {
  TempDir temp;
  const fs::path plain = temp.path() / "list.txt";
  WriteText(plain, "# my pick\n\n2014-12-09-13-21-02\r\n  2015-02-03-08-45-10  \n");
  EXPECT_EQ(ReadTraversalList(plain).names,
            (std::vector<std::string>{"2014-12-09-13-21-02", "2015-02-03-08-45-10"}));

  const char* bad[] = {"a\na\n", "../etc\n", "..\n", "a/b\n", "# only comments\n", "traversal\n"};
  for (const char* text : bad) {
    WriteText(plain, text);
    EXPECT_THROW(ReadTraversalList(plain), Error) << text;
  }
  try {
    WriteText(plain, "x\ny\nx,again\n");
    ReadTraversalList(plain);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 3);
  }
  EXPECT_THROW(ReadTraversalList(temp.path() / "missing.csv"), InputError);
}

TEST(ManifestSelectCli, WritesSelectionAndFailsClearly) {
  TempDir temp;
  const fs::path tags = temp.path() / "tags";
  fs::create_directories(tags);
  WriteText(tags / "t1.yaml", "- night\n");
  WriteText(tags / "t2.yaml", "- night\n- partial\n");
  const fs::path out = temp.path() / "night.csv";
  std::string output;
  const std::string exe = testing::BipmExecutable();
  ASSERT_EQ(testing::RunCommand(exe + " manifest select --tags-dir " + tags.string() +
                                    " --include night --exclude partial --name night --out " +
                                    out.string(),
                                &output),
            0)
      << output;
  EXPECT_EQ(ReadTraversalList(out).names, std::vector<std::string>{"t1"});

  ASSERT_EQ(testing::RunCommand(
                exe + " manifest select --tags-dir " + tags.string() + " --include night", &output),
            0);
  EXPECT_NE(output.find("\nt1,tags: night\nt2,tags: night\n"), std::string::npos) << output;

  WriteText(tags / "t3.yaml", "- night\n - oops: [\n");
  EXPECT_NE(testing::RunCommand(exe + " manifest select --tags-dir " + tags.string(), &output), 0);
  EXPECT_NE(output.find("t3.yaml"), std::string::npos) << output;
}

}  // namespace
}  // namespace bipm
