// apps/bipm/option_cli.h: a field list bound to CLI11 (the types the stage
// commands use: repeatable text lists, int64, required paths, --no-x flags).
#include "option_cli.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace bipm {
namespace {
enum class Shade { kLight, kDark };
}  // namespace

template <>
struct EnumText<Shade> {
  static std::string Name(Shade s) { return s == Shade::kLight ? "light" : "dark"; }
  static Shade Parse(const std::string& s) {
    if (s == "light" || s == "dark") return s == "light" ? Shade::kLight : Shade::kDark;
    throw Error("unknown shade '" + s + "'");
  }
};

namespace {

struct Sample {
  std::filesystem::path input;
  std::filesystem::path calibration;
  std::vector<std::string> overrides;
  int64_t start = 0;
  bool progress = true;
  Shade shade = Shade::kLight;
  std::vector<std::string> tags;
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("input", input, "Input").Flag("INPUT"));
    visit(Field("calibration", calibration, "Calibration").Flag("--calib").Required());
    visit(Field("overrides", overrides, "key=value, repeatable").Flag("--set"));
    visit(Field("start", start, "First timestamp").Range(0, 9e18));
    visit(Field("progress", progress, "Progress bar").Flag("--no-progress").Role(FieldRole::kRun));
    visit(Field("shade", shade, "light | dark"));
    visit(Field("tags", tags, "comma separated").Delimiter(','));
  }
};

struct Negated {
  bool on = true;
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("on", on, "On").Flag("--no-on"));
  }
};

// Parses `args` (after the program name) into a fresh Sample.
Sample Parse(std::vector<std::string> args) {
  CLI::App app;
  Sample s;
  app::BindFields(&app, &s);
  std::reverse(args.begin(), args.end());  // CLI11 takes them last first
  app.parse(args);
  return s;
}

TEST(OptionCli, BindsRepeatableListsInt64PositionalsAndNegatedFlags) {
  const Sample s = Parse({"trav", "--calib", "c.yaml", "--set", "a=1", "--set", "b=2", "--start",
                          "1418132416737115", "--no-progress"});
  EXPECT_EQ(s.input, "trav");
  EXPECT_EQ(s.calibration, "c.yaml");
  EXPECT_EQ(s.overrides, (std::vector<std::string>{"a=1", "b=2"}));
  EXPECT_EQ(s.start, 1418132416737115);
  EXPECT_FALSE(s.progress);
  EXPECT_TRUE(Parse({"--calib", "c"}).progress);
  EXPECT_TRUE(Parse({"--calib", "c"}).overrides.empty());
}

TEST(OptionCli, EnumFieldsParseByNameAndABadNameIsAParseError) {
  EXPECT_EQ(Parse({"--calib", "c", "--shade", "dark"}).shade, Shade::kDark);
  EXPECT_EQ(Parse({"--calib", "c"}).shade, Shade::kLight);
  try {
    Parse({"--calib", "c", "--shade", "grey"});
    ADD_FAILURE() << "no error";
  } catch (const CLI::ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown shade 'grey'"), std::string::npos) << e.what();
  }
}

TEST(OptionCli, DelimitedListSplitsEachWordAndStillRepeats) {
  EXPECT_EQ(Parse({"--calib", "c", "--tags", "a,b", "--tags", "c"}).tags,
            (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(Parse({"--calib", "c", "--set", "a,b"}).overrides, (std::vector<std::string>{"a,b"}));
}

TEST(OptionCli, FieldsCommandLineParsesBackToTheSameFields) {
  Sample s;
  s.input = "trav";
  s.calibration = "c.yaml";
  s.overrides = {"a=1", "b=2"};
  s.start = 42;
  s.progress = false;  // kRun: not on the line
  s.shade = Shade::kDark;
  s.tags = {"x", "y*"};
  const std::string line = FieldsCommandLine(s, "bipm sample");
  EXPECT_EQ(line,
            "bipm sample trav --calib c.yaml --set a=1 --set b=2 --start 42 --shade dark "
            "--tags 'x,y*'");
  // Its words (unquoted) parse back into the same recorded fields.
  std::vector<std::string> words = {"trav",  "--calib", "c.yaml",  "--set", "a=1",
                                    "--set", "b=2",     "--start", "42",    "--shade",
                                    "dark",  "--tags",  "x,y*"};
  EXPECT_EQ(FieldsToYaml(Parse(words)), FieldsToYaml(s));
  // Empty values and unset flags are left out; a --no-x flag shows when off.
  Sample empty;
  EXPECT_EQ(FieldsCommandLine(empty, "bipm sample"), "bipm sample --start 0 --shade light");
  Negated negated;
  EXPECT_EQ(FieldsCommandLine(negated, "x"), "x");
  negated.on = false;
  EXPECT_EQ(FieldsCommandLine(negated, "x"), "x --no-on");
}

TEST(OptionCli, ShellWordQuotesWhatAShellWouldChange) {
  EXPECT_EQ(ShellWord("plain/path-1.csv"), "plain/path-1.csv");
  EXPECT_EQ(ShellWord("a b"), "'a b'");
  EXPECT_EQ(ShellWord("it's"), "'it'\\''s'");
  EXPECT_EQ(ShellWord(""), "''");
}

TEST(OptionCli, RequiredFieldIsRequiredOnTheCommandLineAndByValidateFields) {
  EXPECT_THROW(Parse({"trav"}), CLI::RequiredError);
  Sample s;
  try {
    ValidateFields(s, "sample");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "sample: --calib is required");
  }
  s.calibration = "c";
  EXPECT_NO_THROW(ValidateFields(s, "sample"));
}

TEST(OptionCli, FieldsToJsonListsTheRecordedFields) {
  Sample s;
  s.calibration = "a\"b";
  s.overrides = {"x=1"};
  EXPECT_EQ(FieldsToJson(s),
            "{\"input\": \"\", \"calibration\": \"a\\\"b\", \"overrides\": [\"x=1\"], "
            "\"start\": 0, \"shade\": \"light\", \"tags\": []}");
}

}  // namespace
}  // namespace bipm
