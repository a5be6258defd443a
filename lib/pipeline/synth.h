// `bipm synth`: renders a complete synthetic traversal in the RobotCar
// on-disk layout plus exact ground truth under gt/ (see synth/ground_truth.h).
// The scene, renderer and file writers are lib/synth's (scene.h,
// robotcar_writer.h, ground_truth_writer.h); this runner composes them.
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
