#include "dataset/pairs_bench.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <sstream>

#include "bev/calibration.h"
#include "core/error.h"
#include "core/parallel.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"

namespace bipm {

void PairsBenchOptions::Validate() const {
  BIPM_CHECK(!traversal.empty(), "bench: a traversal is required");
  BIPM_CHECK(!calibration.empty(), "bench: --calib is required");
  BIPM_CHECK(!work_dir.empty(), "bench: --work-dir is required");
  BIPM_CHECK(!threads.empty(), "bench: no thread count given");
  for (int t : threads) BIPM_CHECK(t >= 1 && t <= 1024, "bench: bad thread count ", t);
}

double MeasureDecodeFloor(const fs::path& traversal, const fs::path& calibration, int64_t* frames) {
  const Calibration calib = LoadCalibration(calibration);
  const Traversal t = OpenTraversal(traversal);
  const CameraStream& stream = t.RequireCamera(calib.camera_dir);
  const BayerPattern bayer =
      calib.bayer.empty() ? DefaultBayerPattern(calib.camera_dir) : ParseBayerPattern(calib.bayer);
  const auto start = std::chrono::steady_clock::now();
  tbb::parallel_for(size_t{0}, stream.timestamps.size(), [&](size_t k) {
    try {
      const cv::Mat bgr = LoadBayerImage(t.ImagePath(stream, stream.timestamps[k]), bayer,
                                         calib.demosaic, calib.image_width, calib.image_height);
      (void)bgr;
    } catch (const std::exception&) {
      // Unreadable frames cost what they cost in the real run too.
    }
  });
  if (frames) *frames = static_cast<int64_t>(stream.timestamps.size());
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

PairsBenchResult RunPairsBench(const PairsBenchOptions& options) {
  options.Validate();
  PairsBenchResult result;
  const int saved_threads = GetThreadCount();
  for (int threads : options.threads) {
    SetThreadCount(threads);
    PairsBenchRow row;
    row.threads = threads;
    row.floor_seconds = MeasureDecodeFloor(options.traversal, options.calibration, &row.frames);
    PairsOptions pairs = options.pairs;
    pairs.traversals = {options.traversal};
    pairs.list_file.clear();
    pairs.root.clear();
    pairs.calibration = options.calibration;
    pairs.out = options.work_dir / ("bench_threads_" + std::to_string(threads));
    pairs.dry_run = false;
    std::error_code ec;
    fs::remove_all(pairs.out, ec);
    const PairsSummary summary = RunPairs(pairs);
    fs::remove_all(pairs.out, ec);
    row.labels = summary.items;
    row.pairs_seconds = summary.seconds;
    row.labels_per_second = summary.seconds > 0 ? summary.items / summary.seconds : 0;
    row.ratio = row.floor_seconds > 0 ? summary.seconds / row.floor_seconds : 0;
    row.frames_decoded = summary.frames_decoded;
    row.phase_seconds = summary.phase_seconds;
    result.rows.push_back(row);
  }
  SetThreadCount(saved_threads);
  return result;
}

std::string PairsBenchResult::ToString() const {
  std::ostringstream out;
  out << "| threads | frames | floor s (read+demosaic) | labels | pairs s | labels/s | ratio to "
         "floor "
         "| frames decoded |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    char line[256];
    std::snprintf(line, sizeof(line), "| %d | %lld | %.2f | %lld | %.2f | %.2f | %.2f | %lld |\n",
                  r.threads, static_cast<long long>(r.frames), r.floor_seconds,
                  static_cast<long long>(r.labels), r.pairs_seconds, r.labels_per_second, r.ratio,
                  static_cast<long long>(r.frames_decoded));
    out << line;
  }
  // Where a label's time goes, in worker-milliseconds per label, against the
  // floor's worker-milliseconds per frame (decode is part of both).
  out << "\n| threads | step | worker-ms per label | x floor per frame |\n|---|---|---|---|\n";
  for (const auto& r : rows) {
    const double floor_ms = 1e3 * r.floor_seconds * r.threads / std::max<int64_t>(r.frames, 1);
    double total_ms = 0;
    auto print = [&](const std::string& step, double ms) {
      char line[256];
      std::snprintf(line, sizeof(line), "| %d | %s | %.1f | %.2f |\n", r.threads, step.c_str(), ms,
                    floor_ms > 0 ? ms / floor_ms : 0.0);
      out << line;
    };
    print("floor (read + demosaic one frame)", floor_ms);
    for (const auto& [step, seconds] : r.phase_seconds) {
      const double ms = 1e3 * seconds / std::max<int64_t>(r.labels, 1);
      total_ms += ms;
      if (seconds > 0) print(step, ms);
    }
    print("sum of the steps", total_ms);
    print("whole run (wall x threads)",
          1e3 * r.pairs_seconds * r.threads / std::max<int64_t>(r.labels, 1));
  }
  return out.str();
}

}  // namespace bipm
