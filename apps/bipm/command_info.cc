// `bipm info`: summary and problems of a traversal before a long run.
#include <iostream>

#include "command.h"
#include "core/error.h"
#include "robotcar/inspect.h"

namespace bipm::app {
namespace {

Command RegisterInfo(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "info",
      "Summarise a RobotCar traversal: cameras, frame rates, gaps, VO/INS/GPS coverage, "
      "camera models, and every problem found (with file and line)");
  auto options = std::make_shared<InspectOptions>();
  auto traversal = std::make_shared<std::string>();
  auto models = std::make_shared<std::string>();
  auto extrinsics = std::make_shared<std::string>();
  command
      ->add_option("TRAVERSAL_DIR", *traversal,
                   "Traversal directory (holds stereo.timestamps, "
                   "stereo/centre, vo/vo.csv, gps/ins.csv, ...)")
      ->required();
  command->add_option("--models-dir", *models,
                      "SDK models/ directory (<model>.txt and <model>_distortion_lut.bin)");
  command->add_option("--extrinsics-dir", *extrinsics, "SDK extrinsics/ directory");
  command->add_option("--camera", options->camera,
                      "Only this camera (stereo/centre|left|right, mono_left|right|rear)");
  command->add_flag("--check-images", options->check_images,
                    "Decode every listed image (slow) instead of only checking that it exists");
  command
      ->add_option("--gap-factor", options->gap_factor,
                   "Report gaps longer than this many median frame periods")
      ->capture_default_str();
  SetExample(command,
             "bipm info /data/2014-12-09-13-21-02 --models-dir sdk/models --extrinsics-dir "
             "sdk/extrinsics --camera stereo/centre");
  return {command, [options, traversal, models, extrinsics] {
            options->traversal_dir = *traversal;
            options->models_dir = *models;
            options->extrinsics_dir = *extrinsics;
            options->Validate();
            const TraversalReport report = InspectTraversal(*options);
            std::cout << FormatTraversalReport(report) << std::flush;
            if (!report.ok()) {
              throw Error(report.root.string() + ": traversal not usable: " + report.fatal.front());
            }
          }};
}

}  // namespace

Command MakeInfo(CLI::App& parent) { return RegisterInfo(parent); }
}  // namespace bipm::app
