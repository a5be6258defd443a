// `bipm bench`: labels/second of `bipm pairs` and its ratios to the decode
// floor and the I/O floor.
#include <iostream>

#include "command.h"
#include "option_cli.h"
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
  BindFields(command, options.get());
  SetExample(command,
             "bipm synth --preset demo --out /tmp/demo && bipm bench /tmp/demo --calib "
             "/tmp/demo/calib.yaml --work-dir /tmp/bench --bench-threads 1 2");
  return {command, [=] {
            options->Validate();
            std::cout << RunPairsBench(*options).ToString() << std::flush;
          }};
}

}  // namespace

Command MakeBench(CLI::App& parent) { return RegisterBench(parent); }
}  // namespace bipm::app
