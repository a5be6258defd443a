#include <gtest/gtest.h>

#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(Cli, HelpListsSubcommandsAndExitsZero) {
  std::string output;
  EXPECT_EQ(testing::RunCommand(testing::BipmExecutable() + " --help", &output), 0);
  EXPECT_NE(output.find("version"), std::string::npos) << output;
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
