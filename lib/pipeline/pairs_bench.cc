#include "pipeline/pairs_bench.h"

#include <sys/resource.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "bev/calibration.h"
#include "bev/rig.h"
#include "core/error.h"
#include "core/files.h"
#include "core/parallel.h"
#include "dataset/pairs_manifest.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"

namespace bipm {

PairsOptions BenchPairsDefaults() {
  PairsOptions pairs;
  pairs.stitch.policy = FusionPolicy::kLatest;
  pairs.progress = false;
  pairs.write_ground_truth = false;
  // The floors' ratio times the label builder (issue 17); the refinement's
  // share is vo_refine.py's (refine / label seconds). --poses refined times both.
  pairs.poses = "vo";
  return pairs;
}

bool PairsBenchOptions::IsBenchPairsField(const std::string& key) {
  return key == "policy" || key == "stride" || key == "outputs" || key == "poses";
}

void PairsBenchOptions::Validate() const { ValidateFields(*this, "bench"); }

double MeasureDecodeFloor(const fs::path& traversal, const fs::path& calibration, int64_t* frames) {
  const Calibration calib = LoadCalibration(calibration);
  const Traversal t = OpenTraversal(traversal);
  const CameraStream& stream = t.RequireCamera(calib.camera_dir);
  const BayerPattern bayer = RigBayer(calib);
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

double MeasureEncodeFloor(const fs::path& dataset, const std::vector<std::string>& files,
                          const fs::path& scratch_dir, int64_t* bytes,
                          double* encode_worker_seconds, double* write_worker_seconds) {
  CreateDirectories(scratch_dir);
  std::atomic<int64_t> total_bytes{0}, encode_ns{0}, write_ns{0};
  double seconds = 0;
  constexpr size_t kBatch = 64;  // images held at once (a 1280x960 run: about 100 MB)
  for (size_t begin = 0; begin < files.size(); begin += kBatch) {
    const size_t end = std::min(files.size(), begin + kBatch);
    std::vector<cv::Mat> images(end - begin);
    for (size_t k = begin; k < end; ++k) {
      images[k - begin] = cv::imread((dataset / files[k]).string(), cv::IMREAD_UNCHANGED);
      BIPM_CHECK(!images[k - begin].empty(), "bench: cannot read output ", files[k]);
    }
    const auto start = std::chrono::steady_clock::now();
    tbb::parallel_for(size_t{0}, images.size(), [&](size_t k) {
      const auto t0 = std::chrono::steady_clock::now();
      const std::vector<uint8_t> png = EncodePng(images[k]);
      const auto t1 = std::chrono::steady_clock::now();
      WriteFileAtomic(scratch_dir / (std::to_string(begin + k) + ".png"), png.data(), png.size());
      const auto t2 = std::chrono::steady_clock::now();
      encode_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count();
      write_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(t2 - t1).count();
      total_bytes += static_cast<int64_t>(png.size());
    });
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  std::error_code ec;
  fs::remove_all(scratch_dir, ec);
  if (bytes) *bytes = total_bytes.load();
  if (encode_worker_seconds) *encode_worker_seconds = 1e-9 * static_cast<double>(encode_ns.load());
  if (write_worker_seconds) *write_worker_seconds = 1e-9 * static_cast<double>(write_ns.load());
  return seconds;
}

double PeakRssMib() {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux: KiB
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
    // The I/O floor: every output the run wrote, encoded and written once.
    std::vector<std::string> files;
    const std::string manifest = ReadFileToString(pairs.out / "manifest.jsonl");
    for (const std::string& line : SplitString(manifest, '\n')) {
      if (line.empty()) continue;
      const PairRecord record = ParseRecordJson(line, "manifest.jsonl");
      files.insert(files.end(), record.files.begin(), record.files.end());
    }
    row.outputs = static_cast<int64_t>(files.size());
    row.encode_seconds = MeasureEncodeFloor(
        pairs.out, files, options.work_dir / ("bench_encode_" + std::to_string(threads)),
        &row.output_bytes, &row.encode_worker_seconds, &row.write_worker_seconds);
    row.io_floor_seconds = row.floor_seconds + row.encode_seconds;
    fs::remove_all(pairs.out, ec);
    row.labels = summary.items;
    row.pairs_seconds = summary.seconds;
    row.setup_seconds = summary.setup_seconds;
    row.build_seconds = summary.build_seconds;
    row.finish_seconds = summary.finish_seconds;
    row.labels_per_second = summary.seconds > 0 ? summary.items / summary.seconds : 0;
    row.ratio = row.floor_seconds > 0 ? summary.seconds / row.floor_seconds : 0;
    row.io_ratio = row.io_floor_seconds > 0 ? summary.seconds / row.io_floor_seconds : 0;
    row.frames_decoded = summary.frames_decoded;
    row.cache_peak = summary.cache_peak;
    row.phase_seconds = summary.phase_seconds;
    row.peak_rss_mib = PeakRssMib();
    result.rows.push_back(row);
  }
  SetThreadCount(saved_threads);
  return result;
}

std::string PairsBenchResult::ToString() const {
  std::ostringstream out;
  // The whole run against both floors.
  out << "| threads | frames | decode floor s (read + demosaic each frame) | outputs | MB "
         "| io floor s (decode floor + encode + write each output) | labels | pairs s | labels/s "
         "| x decode floor | x io floor | frames decoded | cache peak frames | peak RSS MiB |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    char line[512];
    std::snprintf(line, sizeof(line),
                  "| %d | %lld | %.2f | %lld | %.1f | %.2f | %lld | %.2f | %.2f | %.2f | %.2f | "
                  "%lld | %lld | %.0f |\n",
                  r.threads, static_cast<long long>(r.frames), r.floor_seconds,
                  static_cast<long long>(r.outputs), 1e-6 * static_cast<double>(r.output_bytes),
                  r.io_floor_seconds, static_cast<long long>(r.labels), r.pairs_seconds,
                  r.labels_per_second, r.ratio, r.io_ratio,
                  static_cast<long long>(r.frames_decoded), static_cast<long long>(r.cache_peak),
                  r.peak_rss_mib);
    out << line;
  }
  out << "\ncache peak: the most decoded frames held at once (one label's window and the"
         " workers' next ones); peak RSS: the process's high-water mark after each row"
         " (getrusage ru_maxrss)\n";
  // Where a label's time goes, in worker-milliseconds per label, against the
  // floor's worker-milliseconds per frame (decode is part of both).
  out << "\n| threads | step | worker-ms per label | x floor per frame |\n|---|---|---|---|\n";
  for (const auto& r : rows) {
    const double floor_ms = 1e3 * r.floor_seconds * r.threads / std::max<int64_t>(r.frames, 1);
    const double per_label = 1e3 * r.threads / static_cast<double>(std::max<int64_t>(r.labels, 1));
    double total_ms = 0;
    auto print = [&](const std::string& step, double ms) {
      char line[256];
      std::snprintf(line, sizeof(line), "| %d | %s | %.1f | %.2f |\n", r.threads, step.c_str(), ms,
                    floor_ms > 0 ? ms / floor_ms : 0.0);
      out << line;
    };
    print("floor (read + demosaic one frame)", floor_ms);
    print("io floor: encode + write the outputs of one label", r.encode_seconds * per_label);
    const double labels = static_cast<double>(std::max<int64_t>(r.labels, 1));
    print("... of which encode (core/png.h)", 1e3 * r.encode_worker_seconds / labels);
    print("... of which atomic write", 1e3 * r.write_worker_seconds / labels);
    for (const auto& [step, seconds] : r.phase_seconds) {
      const double ms = 1e3 * seconds / std::max<int64_t>(r.labels, 1);
      total_ms += ms;
      if (seconds > 0) print(step, ms);
    }
    print("sum of the steps", total_ms);
    // The rest of the whole run: the workers' time outside the steps
    // (waiting for a frame another decodes, the last labels' tail), and
    // the serial parts before and after them.
    print("workers outside the steps (build wall x threads - sum)",
          r.build_seconds * per_label - total_ms);
    print("before the workers: plan, decisions (wall x threads)", r.setup_seconds * per_label);
    print("after the workers: manifests, dataset.yaml (wall x threads)",
          r.finish_seconds * per_label);
    print("whole run (wall x threads)", r.pairs_seconds * per_label);
  }
  return out.str();
}

}  // namespace bipm
