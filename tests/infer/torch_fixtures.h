// Access to the PyTorch reference fixtures written by the infer_torch_fixtures
// CTest (scripts/ist_gan/make_test_fixtures.py).
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#include <optional>

namespace bipm::testing {

// The fixture directory when it is complete (its OK marker exists).
inline std::optional<std::filesystem::path> TorchFixtures() {
  const char* dir = std::getenv("BIPM_INFER_FIXTURES");
  if (dir == nullptr || !std::filesystem::exists(std::filesystem::path(dir) / "OK")) {
    return std::nullopt;
  }
  return std::filesystem::path(dir);
}

#define BIPM_REQUIRE_TORCH_FIXTURES(var)                                               \
  const auto var##_opt = ::bipm::testing::TorchFixtures();                             \
  if (!var##_opt) {                                                                    \
    GTEST_SKIP() << "PyTorch fixtures absent (python3 torch/onnx missing, or run via " \
                    "ctest so infer_torch_fixtures runs first)";                       \
  }                                                                                    \
  const std::filesystem::path var = *var##_opt

inline double MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  EXPECT_EQ(a.total(), b.total());
  if (a.total() != b.total()) return 1e30;
  cv::Mat fa = a.reshape(1, 1), fb = b.reshape(1, 1);
  return cv::norm(fa, fb, cv::NORM_INF);
}

}  // namespace bipm::testing
