// `bipm calibrate`: refine the road plane of a calibration file from a traversal.
#include <iostream>

#include "command.h"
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
  auto traversal = std::make_shared<std::string>();
  auto calib = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto models = std::make_shared<std::string>();
  auto report = std::make_shared<std::string>();
  auto overlay = std::make_shared<std::string>();
  auto no_overlay = std::make_shared<bool>(false);
  command
      ->add_option("TRAVERSAL", *traversal,
                   "Traversal directory (stereo.timestamps, images, vo/vo.csv)")
      ->required();
  command->add_option("--calib", *calib, "Initial calibration file (YAML, lib/bev format)")
      ->required();
  command->add_option("--out", *out, "Refined calibration file to write")->required();
  command->add_option(
      "--models-dir", *models,
      "Camera models directory (default: the calibration's, else <traversal>/models)");
  command->add_option("--frames", options->frames, "Number of frame pairs, spread over the range")
      ->capture_default_str();
  command->add_option("--start", options->start,
                      "First timestamp (microseconds; 0 = traversal start)");
  command->add_option("--end", options->end, "Last timestamp (microseconds; 0 = traversal end)");
  command->add_flag("--estimate-yaw", options->estimate_yaw,
                    "Also estimate the camera's yaw offset about the vehicle z axis");
  command
      ->add_option("--baseline", options->target_baseline,
                   "VO distance between the frames of a pair, metres")
      ->capture_default_str();
  command->add_option("--min-baseline", options->min_baseline, "Shortest accepted pair distance, m")
      ->capture_default_str();
  command->add_option("--max-baseline", options->max_baseline, "Longest accepted pair distance, m")
      ->capture_default_str();
  command
      ->add_option("--levels", options->pyramid_levels,
                   "Image pyramid levels (0 = automatic: coarsest level >= 80 px wide)")
      ->capture_default_str();
  command->add_option("--loss", options->photometric.loss, "Robust loss: cauchy|huber")
      ->capture_default_str();
  command
      ->add_option("--loss-scale", options->photometric.loss_scale,
                   "Robust loss scale, grey levels of [0, 1]")
      ->capture_default_str();
  command
      ->add_option("--max-pixels", options->photometric.max_pixels_per_pair,
                   "Road pixels per pair and level")
      ->capture_default_str();
  command
      ->add_option("--min-gradient", options->photometric.min_gradient,
                   "Weakest grey-level gradient of a used pixel (per pixel, [0, 1] grey)")
      ->capture_default_str();
  command
      ->add_option("--max-range", options->photometric.max_forward,
                   "Farthest road point used, metres ahead")
      ->capture_default_str();
  command->add_option("--report", *report, "Report path (default <out>.report.yaml)");
  command->add_option("--overlay", *overlay, "Overlay image path (default <out>.overlay.png)");
  command->add_flag("--no-overlay", *no_overlay, "Do not write the overlay image");
  SetExample(command,
             "bipm calibrate /data/synth_demo --calib /data/synth_demo/calib_initial.yaml "
             "--out calib/refined.yaml --frames 20 --threads 4");
  return {command, [=] {
            options->traversal = *traversal;
            options->calibration = *calib;
            options->output = *out;
            options->models_dir = *models;
            options->report = *report;
            options->overlay = *overlay;
            options->write_overlay = !*no_overlay;
            options->Validate();
            const CalibrateResult result = Calibrate(*options);
            std::cout << CalibrateReportYaml(*options, result) << std::flush;
          }};
}

}  // namespace

Command MakeCalibrate(CLI::App& parent) { return RegisterCalibrate(parent); }
}  // namespace bipm::app
