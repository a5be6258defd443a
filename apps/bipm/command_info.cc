// `bipm info`: summary and problems of a traversal before a long run.
#include <iostream>

#include "command.h"
#include "core/error.h"
#include "option_cli.h"
#include "robotcar/inspect.h"

namespace bipm::app {
namespace {

Command RegisterInfo(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "info",
      "Summarise a RobotCar traversal: cameras, frame rates, gaps, VO/INS/GPS coverage, "
      "camera models, and every problem found (with file and line)");
  auto options = std::make_shared<InspectOptions>();
  BindFields(command, options.get());
  SetExample(command,
             "bipm info /data/2014-12-09-13-21-02 --models-dir sdk/models --extrinsics-dir "
             "sdk/extrinsics --camera stereo/centre");
  return {command, [options] {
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
