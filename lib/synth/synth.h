// `bipm synth`: renders a complete synthetic traversal in the RobotCar
// on-disk layout plus exact ground truth under gt/ (see ground_truth.h).
#pragma once

#include <filesystem>

#include "synth/synth_options.h"

namespace bipm {

struct SynthReport {
  int frames = 0;
  double seconds = 0;            // whole run, wall clock
  double render_seconds = 0;     // rendering + writing the frames
  double frames_per_second = 0;  // frames / render_seconds
};

// Writes the traversal into out_dir (created; existing files are replaced).
SynthReport RunSynth(const SynthOptions& options, const std::filesystem::path& out_dir);

// Renders `frames` frames in memory (nothing written) and measures the rate,
// excluding the one-off ray table.
SynthReport BenchmarkSynth(const SynthOptions& options, int frames);

}  // namespace bipm
