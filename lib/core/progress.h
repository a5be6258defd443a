// A thread-safe progress bar with rate and ETA on stderr. Silent when stderr
// is not a terminal unless forced, so logs and CI output stay readable.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace bipm {

class ProgressBar {
 public:
  ProgressBar(std::string label, int64_t total);
  ~ProgressBar();
  void Advance(int64_t count = 1);
  void Finish();
  double ElapsedSeconds() const;

 private:
  void Draw(bool final_draw);
  std::string label_;
  int64_t total_;
  std::atomic<int64_t> done_{0};
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  std::mutex mutex_;
  bool enabled_;
  bool finished_ = false;
};

}  // namespace bipm
