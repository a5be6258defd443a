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
  CLI::App* check = command->add_subcommand(
      "check", "Check that every traversal of a list is downloaded completely enough for pairs");
  BindFields(check, options.get());
  SetExample(check,
             "bipm manifest check /data/robotcar --list data_manifest/night.csv "
             "--camera stereo/centre --out night_check.csv");
  return [check, options] {
    if (!check->parsed()) return;
    const ManifestCheckReport report = RunManifestCheck(*options);
    std::cout << FormatManifestCheck(report) << std::flush;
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
