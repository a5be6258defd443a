// `bipm manifest select|check`: choose traversals by condition tags, and check
// a download against a selection before a long run.
#include <iostream>

#include "command.h"
#include "core/log.h"
#include "dataset/manifest_select.h"

namespace bipm::app {
namespace {

Command RegisterManifest(CLI::App& parent) {
  CLI::App* command =
      parent.add_subcommand("manifest", "Select traversals by condition tags; check a download");
  command->require_subcommand(1);
  SetExample(command,
             "bipm manifest select --tags-dir sdk/tags --include night --exclude partial "
             "--out night.csv");

  auto select_options = std::make_shared<SelectOptions>();
  CLI::App* select = command->add_subcommand(
      "select", "Write the traversals whose tags include all --include and none of --exclude");
  select
      ->add_option("--tags-dir", select_options->tags_dir,
                   "Directory of <traversal>.yaml tag lists (the SDK's tags/)")
      ->required();
  select
      ->add_option("--include", select_options->include,
                   "Tags that must all be present (comma separated; 'name*' = prefix)")
      ->delimiter(',');
  select
      ->add_option("--exclude", select_options->exclude,
                   "Tags of which none may be present (comma separated; 'name*' = prefix)")
      ->delimiter(',');
  select->add_option("--name", select_options->name, "Selection name recorded in the file")
      ->capture_default_str();
  select->add_option("--out", select_options->out, "Output CSV (default: stdout)");
  select->add_flag("--table", select_options->table,
                   "Write 'traversal,tags' (all tags) instead of 'traversal,reason'");
  SetExample(select,
             "bipm manifest select --tags-dir sdk/tags --include overcast "
             "--exclude rain,partial,alternate-route --name overcast --out overcast.csv");

  return {command, [select, select_options] {
            if (select->parsed()) {
              Selection selection;
              const std::string text = RunManifestSelect(*select_options, &selection);
              if (select_options->out.empty()) {
                std::cout << text;
              } else {
                LogInfo("manifest select: ", selection.traversals.size(), " of ",
                        selection.considered, " traversals -> ", select_options->out.string());
              }
            }
          }};
}

}  // namespace
BIPM_REGISTER_COMMAND(20, RegisterManifest);
}  // namespace bipm::app
