// `bipm calibrate`: refine the road plane of a calibration file from a traversal.
#include <iostream>

#include "command.h"
#include "option_cli.h"
#include "pipeline/calibrate.h"

namespace bipm::app {
namespace {

Command RegisterCalibrate(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "calibrate",
      "Estimate the camera height, pitch and roll relative to the road (optionally the camera's "
      "yaw offset) from a traversal's own images and VO, by photometric alignment of road pixels "
      "between frame pairs (Ceres). Writes the refined calibration file, a report "
      "(<out>.report.yaml) and a before/after BEV overlay (<out>.overlay.png); writes nothing "
      "when the data cannot determine the plane");
  auto options = std::make_shared<CalibrateOptions>();
  BindFields(command, options.get());
  SetExample(command,
             "bipm calibrate /data/synth_demo --calib /data/synth_demo/calib_initial.yaml "
             "--out calib/refined.yaml --frames 20 --threads 4");
  return {command, [options] {
            options->Validate();
            const CalibrateResult result = Calibrate(*options);
            std::cout << CalibrateReportYaml(result.options, result) << std::flush;
          }};
}

}  // namespace

Command MakeCalibrate(CLI::App& parent) { return RegisterCalibrate(parent); }
}  // namespace bipm::app
