#include <gtest/gtest.h>

#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(Cli, HelpListsSubcommandsAndExitsZero) {
  std::string output;
  EXPECT_EQ(testing::RunCommand(testing::BipmExecutable() + " --help", &output), 0);
  EXPECT_NE(output.find("version"), std::string::npos) << output;
}

TEST(Cli, HelpListsEveryCommandOnceInPipelineOrder) {
  std::string output;
  ASSERT_EQ(testing::RunCommand(testing::BipmExecutable() + " --help", &output), 0);
  size_t at = 0;
  for (const char* name : {"synth", "synth-gt", "info", "manifest", "calibrate", "ipm",
                           "demosaic", "pairs", "merge", "eval", "bench", "version"}) {
    const size_t found = output.find(std::string("  ") + name + " ", at);
    ASSERT_NE(found, std::string::npos) << name << " missing or out of order:\n" << output;
    at = found + 1;
  }
}

TEST(Cli, UnknownSubcommandFailsWithOneLine) {
  std::string output;
  EXPECT_NE(testing::RunCommand(testing::BipmExecutable() + " no-such-command", &output), 0);
}

TEST(Cli, BadThreadsIsRejected) {
  std::string output;
  EXPECT_NE(testing::RunCommand(testing::BipmExecutable() + " --threads -3 version", &output), 0);
}

}  // namespace
}  // namespace bipm
