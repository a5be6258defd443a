// `bipm demosaic`: demosaiced colour images of a traversal's frames and the
// time per frame of the calibration's (or --method's) demosaicing.
#include <iostream>

#include "command.h"
#include "option_cli.h"
#include "pipeline/demosaic_frames.h"

namespace bipm::app {
namespace {

Command RegisterDemosaic(CLI::App& parent) {
  auto options = std::make_shared<DemosaicFramesOptions>();
  CLI::App* c = parent.add_subcommand(
      "demosaic",
      "Demosaic a traversal's frames (raw, not undistorted) and time it per frame, one thread");
  BindFields(c, options.get());
  SetExample(c,
             "bipm demosaic /tmp/demo --calib calib/synth/demo.yaml --method vng --out /tmp/vng");
  return {c, [options] { std::cout << DemosaicFrames(*options).ToString() << std::flush; }};
}

}  // namespace

Command MakeDemosaic(CLI::App& parent) { return RegisterDemosaic(parent); }
}  // namespace bipm::app
