#include "testing/test_util.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <vector>

#include "core/error.h"
#include "core/files.h"

namespace bipm::testing {

TempDir::TempDir(const std::string& prefix) {
  static std::atomic<int> counter{0};
  path_ = std::filesystem::temp_directory_path() /
          Concat(prefix, "_", ::getpid(), "_", counter.fetch_add(1));
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

void WriteText(const std::filesystem::path& path, const std::string& text) {
  if (!path.parent_path().empty()) std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  BIPM_CHECK(out.good(), "cannot write ", path.string());
}

TempDir::~TempDir() {
  if (std::getenv("BIPM_KEEP_TEST_DIRS") == nullptr) {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
}

std::optional<std::filesystem::path> SdkReferenceDir() {
  std::vector<std::filesystem::path> candidates;
  if (const char* env = std::getenv("BIPM_SHARED_DIR")) candidates.emplace_back(env);
  candidates.emplace_back(std::filesystem::path(BIPM_SOURCE_DIR) / ".." / "shared");
  for (const auto& shared : candidates) {
    const auto dir = shared / "robotcar-sdk-reference";
    if (std::filesystem::exists(dir / "models")) return dir;
  }
  return std::nullopt;
}

std::string BipmExecutable() {
  if (const char* env = std::getenv("BIPM_EXE")) return env;
  return std::string(BIPM_BINARY_DIR) + "/apps/bipm";
}

int RunCommand(const std::string& command, std::string* output) {
  const std::string full = command + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (pipe == nullptr) return -1;
  std::array<char, 4096> buffer;
  std::string text;
  size_t n;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) text.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  if (output) *output = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

cv::Mat MakeMosaic(int width, int height, const std::string& pattern, const cv::Vec3b& bgr) {
  cv::Mat mosaic(height, width, CV_8UC1);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const char colour = pattern[(r % 2) * 2 + (c % 2)];
      mosaic.at<uint8_t>(r, c) = colour == 'B' ? bgr[0] : colour == 'G' ? bgr[1] : bgr[2];
    }
  }
  return mosaic;
}

std::map<std::string, std::string> FileTree(const std::filesystem::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(root)) {
    if (entry.is_regular_file()) {
      files[std::filesystem::relative(entry.path(), root).string()] =
          ReadFileToString(entry.path());
    }
  }
  return files;
}

void ExpectSameTree(const std::filesystem::path& a, const std::filesystem::path& b) {
  const auto ta = FileTree(a), tb = FileTree(b);
  std::set<std::string> names;
  for (const auto& [name, bytes] : ta) names.insert(name);
  for (const auto& [name, bytes] : tb) names.insert(name);
  for (const std::string& name : names) {
    const auto ia = ta.find(name), ib = tb.find(name);
    ASSERT_TRUE(ia != ta.end()) << name << " only in " << b;
    ASSERT_TRUE(ib != tb.end()) << name << " only in " << a;
    EXPECT_TRUE(ia->second == ib->second) << name << " differs";
  }
}

}  // namespace bipm::testing
