// `bipm bench`: throughput of `bipm pairs` against two floors:
//  - the decode floor: read and demosaic every input frame once (what any
//    label builder must pay);
//  - the I/O floor: the decode floor plus encoding (with the project's PNG
//    encoder, core/png.h) and writing every output of the run once (what any
//    builder of these outputs must pay on top).
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/pairs.h"

namespace bipm {

// The timed runs' defaults: pairs' own, but the paper's fusion policy
// (latest, the SDK peer's too), no progress bar and no ground truth (real
// data has none; time that path).
PairsOptions BenchPairsDefaults();

struct PairsBenchOptions {
  // Traversal and calibration to time. Required.
  fs::path traversal;
  fs::path calibration;
  // Scratch directory for the datasets (removed per run). Required.
  fs::path work_dir;
  // Thread counts to time, each a full fresh run. Default {1, 2}.
  std::vector<int> threads = {1, 2};
  // Options of the timed runs (traversal, calib, out are set by the bench).
  PairsOptions pairs = BenchPairsDefaults();

  // The one list of the fields (core/option_fields.h): the CLI and Validate.
  // The pairs fields bench exposes come from PairsOptions' own list.
  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kPath = FieldRole::kRun;
    visit(Field("traversal", traversal, "Traversal directory (e.g. bipm synth --preset demo)")
              .Flag("TRAVERSAL")
              .Required()
              .Role(kPath));
    visit(Field("calibration", calibration, "Calibration file")
              .Flag("--calib")
              .Required()
              .Role(kPath));
    visit(Field("work_dir", work_dir, "Scratch directory for the timed datasets")
              .Required()
              .Role(kPath));
    // One report row per count: recorded, while no timed run's bytes change.
    visit(Field("threads", threads, "Thread counts to time")
              .Flag("--bench-threads")
              .Role(FieldRole::kRecord)
              .Check([](const std::vector<int>& counts) {
                BIPM_CHECK(!counts.empty(), "no thread count given");
                for (int t : counts)
                  BIPM_CHECK(t >= 1 && t <= 1024, "must be in [1, 1024], got ", t);
              }));
    pairs.VisitFields([&visit](const auto& f) {
      if (IsBenchPairsField(f.key)) visit(f);
    });
  }
  // The pairs fields bench exposes: policy, stride, outputs, poses.
  static bool IsBenchPairsField(const std::string& key);
  // Throws Error naming the option.
  void Validate() const;
};

struct PairsBenchRow {
  int threads = 0;
  int64_t frames = 0;         // frames read by the floor pass
  double floor_seconds = 0;   // decode floor: read + demosaic every frame once
  int64_t outputs = 0;        // output images of the run (every file of the manifest)
  int64_t output_bytes = 0;   // their PNG bytes
  double encode_seconds = 0;  // encode + atomic write of each output once
  // ... its two parts, summed over the workers (worker-seconds).
  double encode_worker_seconds = 0, write_worker_seconds = 0;
  double io_floor_seconds = 0;  // floor_seconds + encode_seconds
  int64_t labels = 0;           // labels processed (written + skipped)
  double pairs_seconds = 0;     // the whole RunPairs
  // ... its wall-clock parts (PairsSummary): before, while and after the
  // workers build the labels.
  double setup_seconds = 0, build_seconds = 0, finish_seconds = 0;
  double labels_per_second = 0;
  double ratio = 0;            // pairs_seconds / floor_seconds
  double io_ratio = 0;         // pairs_seconds / io_floor_seconds
  int64_t frames_decoded = 0;  // by RunPairs (== frames: each decoded once)
  int64_t cache_peak = 0;      // most decoded frames resident at once (the window)
  // The process's peak resident set after this row (getrusage ru_maxrss: a
  // high-water mark, so it never falls from one row to the next).
  double peak_rss_mib = 0;
  // RunPairs' PairsSummary::phase_seconds (summed over the workers).
  std::map<std::string, double> phase_seconds;
};

struct PairsBenchResult {
  std::vector<PairsBenchRow> rows;
  std::string ToString() const;  // Markdown tables
};

PairsBenchResult RunPairsBench(const PairsBenchOptions& options);

// Reads and demosaics every frame of the calibration's camera once, in
// parallel; returns the seconds taken and the frame count.
double MeasureDecodeFloor(const fs::path& traversal, const fs::path& calibration, int64_t* frames);

// Encodes (EncodePng, core/png.h) and writes atomically into scratch_dir
// every image of `files` (paths under dataset) once, in parallel; the images
// are read beforehand, in batches, outside the timing. Returns the seconds
// of encoding and writing; *bytes gets the encoded size, the last two the
// worker-seconds of encoding and of writing (either may be null).
double MeasureEncodeFloor(const fs::path& dataset, const std::vector<std::string>& files,
                          const fs::path& scratch_dir, int64_t* bytes,
                          double* encode_worker_seconds = nullptr,
                          double* write_worker_seconds = nullptr);

// The peak resident set of this process so far, MiB (getrusage ru_maxrss).
double PeakRssMib();

}  // namespace bipm
