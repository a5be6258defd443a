// Shared test helpers: temporary directories and the optional ../shared data.
#pragma once

#include <cmath>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

namespace bipm::testing {

// Radians per degree.
inline constexpr double kDeg = M_PI / 180.0;

// A fresh directory under the system temp dir, removed when the object dies.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "bipm_test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// ../shared/robotcar-sdk-reference beside the project, if present.
std::optional<std::filesystem::path> SdkReferenceDir();

// Path to the built bipm executable (from the BIPM_EXE environment variable
// that CTest sets).
std::string BipmExecutable();

// Writes `text` to `path`, creating its folder; throws when it cannot.
void WriteText(const std::filesystem::path& path, const std::string& text);

// Runs a shell command, returns its exit status; stdout+stderr into *output.
int RunCommand(const std::string& command, std::string* output);

// A mosaic whose every pixel holds the channel of `pattern` ("GBRG", ...) at
// its position, taken from the colour (b, g, r).
cv::Mat MakeMosaic(int width, int height, const std::string& pattern, const cv::Vec3b& bgr);

// Every regular file under root: relative path -> bytes.
std::map<std::string, std::string> FileTree(const std::filesystem::path& root);

// gtest failures for every file only in a or only in b, and every file whose
// bytes differ (byte-identical outputs across threads, shards, resumes).
void ExpectSameTree(const std::filesystem::path& a, const std::filesystem::path& b);

}  // namespace bipm::testing
