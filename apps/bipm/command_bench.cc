// `bipm bench`: labels/second of `bipm pairs` and its ratios to the decode
// floor and the I/O floor.
#include <array>
#include <iostream>

#include "command.h"
#include "pipeline/pairs_bench.h"

namespace bipm::app {
namespace {

Command RegisterBench(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "bench",
      "Time `bipm pairs` on a traversal for several thread counts: labels/second, the ratio of "
      "the whole run to the decode floor (reading + demosaicing every input frame once) and to "
      "the I/O floor (the decode floor + encoding and writing every output of the run once with "
      "the project's PNG encoder), the time of each step and the peak RSS. Ground truth is not "
      "written (real data has none). scripts/bench/sdk_peer.py sets `bipm pairs` beside an "
      "SDK-style label builder");
  command->fallthrough();
  auto options = std::make_shared<PairsBenchOptions>();
  auto strings = std::make_shared<std::array<std::string, 4>>();
  auto threads = std::make_shared<std::vector<int>>(options->threads);
  command
      ->add_option("TRAVERSAL", (*strings)[0],
                   "Traversal directory (e.g. bipm synth --preset demo)")
      ->required();
  command->add_option("--calib", (*strings)[1], "Calibration file")->required();
  command->add_option("--work-dir", (*strings)[2], "Scratch directory for the timed datasets")
      ->required();
  // The paper's policy and the SDK peer's, not pairs' default (robust).
  (*strings)[3] = "latest";
  command
      ->add_option("--policy", (*strings)[3],
                   "Fusion policy of the timed runs (latest: the paper's, and the SDK peer's)")
      ->capture_default_str();
  command->add_option("--bench-threads", *threads, "Thread counts to time")->capture_default_str();
  command->add_option("--stride", options->pairs.stride, "Label stride of the timed runs")
      ->capture_default_str();
  command
      ->add_option("--outputs", options->pairs.outputs,
                   "Images the timed runs write (bipm pairs --outputs)")
      ->capture_default_str();
  SetExample(command,
             "bipm synth --preset demo --out /tmp/demo && bipm bench /tmp/demo --calib "
             "/tmp/demo/calib.yaml --work-dir /tmp/bench --bench-threads 1 2");
  return {command, [=] {
            options->traversal = (*strings)[0];
            options->calibration = (*strings)[1];
            options->work_dir = (*strings)[2];
            options->pairs.stitch.policy = ParseFusionPolicy((*strings)[3]);
            options->threads = *threads;
            options->pairs.progress = false;
            options->pairs.write_ground_truth = false;  // real data has none; time that path
            options->Validate();
            std::cout << RunPairsBench(*options).ToString() << std::flush;
          }};
}

}  // namespace

Command MakeBench(CLI::App& parent) { return RegisterBench(parent); }
}  // namespace bipm::app
