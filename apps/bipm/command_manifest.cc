// `bipm manifest select|check`: choose traversals by condition tags, and check
// a download against a selection before a long run.
#include <functional>
#include <iostream>

#include "command.h"
#include "core/error.h"
#include "core/log.h"
#include "dataset/manifest_check.h"
#include "dataset/manifest_select.h"
#include "option_cli.h"

namespace bipm::app {
namespace {

// `manifest select`: its flags; the returned callback runs it when parsed.
std::function<void()> RegisterSelect(CLI::App* command) {
  auto options = std::make_shared<SelectOptions>();
  CLI::App* select = command->add_subcommand(
      "select", "Write the traversals whose tags include all --include and none of --exclude");
  BindFields(select, options.get());
  SetExample(select,
             "bipm manifest select --tags-dir sdk/tags --include overcast "
             "--exclude rain,partial,alternate-route --name overcast --out overcast.csv");
  return [select, options] {
    if (!select->parsed()) return;
    Selection selection;
    const std::string text = RunManifestSelect(*options, &selection);
    if (options->out.empty()) {
      std::cout << text;
    } else {
      LogInfo("manifest select: ", selection.traversals.size(), " of ", selection.considered,
              " traversals -> ", options->out.string());
    }
  };
}

// `manifest check`: its flags; the returned callback runs it when parsed.
std::function<void()> RegisterCheck(CLI::App* command) {
  auto options = std::make_shared<ManifestCheckOptions>();
  auto max_problems = std::make_shared<int>(5);
  CLI::App* check = command->add_subcommand(
      "check", "Check that every traversal of a list is downloaded completely enough for pairs");
  check->add_option("root", options->root, "Directory holding the traversal folders")->required();
  check
      ->add_option("--list", options->list_file,
                   "Traversal list (a data_manifest/*.csv selection or one name per line)")
      ->required();
  check->add_option("--camera", options->camera, "Camera whose frames become labels")
      ->capture_default_str();
  check->add_option("--stride", options->stride, "Label estimate: every N-th frame (as pairs)")
      ->capture_default_str();
  check
      ->add_option("--min-motion", options->min_motion,
                   "Label estimate: metres of VO motion since the previous counted frame")
      ->capture_default_str();
  check
      ->add_option("--min-vo-coverage", options->min_vo_coverage,
                   "INCOMPLETE below this fraction of frames with continuous VO")
      ->capture_default_str();
  check->add_flag("--require-ins", options->require_ins,
                  "A missing or unreadable gps/ins.csv makes a traversal INCOMPLETE");
  check->add_flag("--check-images", options->check_images,
                  "Decode every image of the camera (slow; default: existence only)");
  check->add_option("--models-dir", options->models_dir, "Also check the SDK camera model");
  check->add_option("--extrinsics-dir", options->extrinsics_dir, "Also check extrinsics");
  check->add_option("--out", options->out, "Also write a CSV report, one row per traversal");
  check->add_option("--max-problems", *max_problems, "Problems listed per traversal (-1 = all)")
      ->capture_default_str();
  SetExample(check,
             "bipm manifest check /data/robotcar --list data_manifest/night.csv "
             "--camera stereo/centre --out night_check.csv");
  return [check, options, max_problems] {
    if (!check->parsed()) return;
    // "stereo/centre/" names the same camera as "stereo/centre".
    while (options->camera.size() > 1 && options->camera.back() == '/') options->camera.pop_back();
    const ManifestCheckReport report = RunManifestCheck(*options);
    std::cout << FormatManifestCheck(report, *max_problems) << std::flush;
    // Exit status 1 (via main) when anything needed is missing.
    if (!report.AllOk()) {
      throw Error(Concat(
          "manifest check: ", report.traversals.size() - report.CountVerdict(TraversalVerdict::kOk),
          " of ", report.traversals.size(), " traversals are not usable as they are"));
    }
  };
}

Command RegisterManifest(CLI::App& parent) {
  CLI::App* command =
      parent.add_subcommand("manifest", "Select traversals by condition tags; check a download");
  command->require_subcommand(1);
  SetExample(command,
             "bipm manifest select --tags-dir sdk/tags --include night --exclude partial "
             "--out night.csv");
  // Registered in the order `bipm manifest --help` lists them.
  const std::function<void()> select = RegisterSelect(command);
  const std::function<void()> check = RegisterCheck(command);
  return {command, [select, check] {
            check();
            select();
          }};
}

}  // namespace

Command MakeManifest(CLI::App& parent) { return RegisterManifest(parent); }
}  // namespace bipm::app
