// `bipm bench`: throughput of `bipm pairs` against its floor, the time to
// read and demosaic every input frame once (what any label builder must pay).
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "dataset/pairs.h"

namespace bipm {

struct PairsBenchOptions {
  // Traversal and calibration to time. Required.
  fs::path traversal;
  fs::path calibration;
  // Scratch directory for the datasets (removed per run). Required.
  fs::path work_dir;
  // Thread counts to time, each a full fresh run. Default {1, 2}.
  std::vector<int> threads = {1, 2};
  // Options of the timed runs (traversal, calib, out are set by the bench).
  PairsOptions pairs;
  void Validate() const;
};

struct PairsBenchRow {
  int threads = 0;
  int64_t frames = 0;        // frames read by the floor pass
  double floor_seconds = 0;  // read + demosaic every frame once
  int64_t labels = 0;        // labels processed (written + skipped)
  double pairs_seconds = 0;  // the whole RunPairs
  double labels_per_second = 0;
  double ratio = 0;            // pairs_seconds / floor_seconds
  int64_t frames_decoded = 0;  // by RunPairs (== frames: each decoded once)
  // RunPairs' PairsSummary::phase_seconds (summed over the workers).
  std::map<std::string, double> phase_seconds;
};

struct PairsBenchResult {
  std::vector<PairsBenchRow> rows;
  std::string ToString() const;  // a Markdown table
};

PairsBenchResult RunPairsBench(const PairsBenchOptions& options);

// Reads and demosaics every frame of the calibration's camera once, in
// parallel; returns the seconds taken and the frame count.
double MeasureDecodeFloor(const fs::path& traversal, const fs::path& calibration, int64_t* frames);

}  // namespace bipm
