// `bipm demosaic`: demosaiced colour images of a traversal's frames and the
// time per frame of the calibration's (or --method's) demosaicing.
#include <iostream>

#include "command.h"
#include "pipeline/demosaic_frames.h"

namespace bipm::app {
namespace {

struct DemosaicCli {
  std::string traversal, calib, out, method;
  std::vector<std::string> overrides;
  int every = 1, repeats = 1;
};

Command RegisterDemosaic(CLI::App& parent) {
  auto cli = std::make_shared<DemosaicCli>();
  CLI::App* c = parent.add_subcommand(
      "demosaic",
      "Demosaic a traversal's frames (raw, not undistorted) and time it per frame, one thread");
  c->add_option("traversal", cli->traversal, "RobotCar traversal directory")->required();
  c->add_option("--calib", cli->calib, "Calibration YAML (camera.dir, bayer, demosaic, size)")
      ->required();
  c->add_option("--method", cli->method,
                "bilinear|vng|edge-aware|malvar (default: the calibration's camera.demosaic)");
  c->add_option("--set", cli->overrides, "Override one calibration value, key=value (repeatable)");
  c->add_option("--out", cli->out, "Write <out>/<timestamp>.png (BGR); default: only time");
  c->add_option("--every", cli->every, "Use every N-th frame (default 1)")
      ->check(CLI::PositiveNumber);
  c->add_option("--repeats", cli->repeats, "Demosaic each frame N times for the timing")
      ->check(CLI::Range(1, 1000));
  SetExample(c,
             "bipm demosaic /tmp/demo --calib calib/synth/demo.yaml --method vng --out /tmp/vng");
  return {c, [cli] {
            DemosaicFramesOptions options;
            options.traversal = cli->traversal;
            options.calibration = cli->calib;
            options.overrides = cli->overrides;
            if (!cli->method.empty()) options.method = ParseDemosaicMethod(cli->method);
            options.out = cli->out;
            options.every = cli->every;
            options.repeats = cli->repeats;
            std::cout << DemosaicFrames(options).ToString() << std::flush;
          }};
}

}  // namespace

Command MakeDemosaic(CLI::App& parent) { return RegisterDemosaic(parent); }
}  // namespace bipm::app
