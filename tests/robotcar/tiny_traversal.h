// Writes small RobotCar-layout traversals for tests: Bayer PNGs, timestamps,
// VO, INS and GPS CSVs whose values follow known formulas.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "geometry/pose.h"
#include "robotcar/problems.h"
#include "testing/test_util.h"

namespace bipm::testing {

struct TinyTraversalSpec {
  int frames = 16;
  int64_t start = 1418381798000000;  // 2014-12-12
  int64_t period = 62500;            // 16 Hz
  int width = 64, height = 48;
  bool vo = true, ins = true, gps = true;
  double speed = 5.0;  // m/s forward along north
};

// The frame timestamps a spec produces.
std::vector<int64_t> TinyFrameTimes(const TinyTraversalSpec& spec);
// Writes the traversal under `root` (created).
void WriteTinyTraversal(const std::filesystem::path& root, const TinyTraversalSpec& spec);
std::string ReadText(const std::filesystem::path& path);

// Whether a problem about `file` (at `line`, any line when 0) has `needle` in
// its message; DumpProblems lists them all for a failure message.
bool HasProblem(const std::vector<Problem>& problems, const std::filesystem::path& file,
                int64_t line, const std::string& needle);
std::string DumpProblems(const std::vector<Problem>& problems);

// The INS header and a row with consistent northing/easting for lat/lon.
extern const char kInsHeader[];
extern const char kGpsHeader[];
std::string InsRowText(int64_t timestamp, double latitude, double longitude, double altitude,
                       double roll, double pitch, double yaw, const std::string& zone = "30U");
std::string GpsRowText(int64_t timestamp, double latitude, double longitude, double altitude,
                       const std::string& zone = "30U");

// Runs `fn` and succeeds when it throws InputError whose message contains
// every one of `needles` (file names, line numbers, words).
template <typename Fn>
::testing::AssertionResult ThrowsInputError(Fn fn, const std::vector<std::string>& needles) {
  try {
    fn();
  } catch (const InputError& e) {
    const std::string what = e.what();
    for (const auto& needle : needles) {
      if (what.find(needle) == std::string::npos) {
        return ::testing::AssertionFailure() << "message '" << what << "' lacks '" << needle << "'";
      }
    }
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw a non-InputError: " << e.what();
  }
  return ::testing::AssertionFailure() << "did not throw";
}

}  // namespace bipm::testing
