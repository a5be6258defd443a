// `bipm pairs`: stitched BEV labels from future frames -> training pairs.
#include <array>
#include <iostream>

#include "command.h"
#include "option_cli.h"
#include "pipeline/pairs.h"

namespace bipm::app {
namespace {

Command RegisterPairs(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "pairs",
      "Build (front image, stitched BEV label) training pairs: for every label frame, the road "
      "seen by the following frames is stitched into its BEV grid with the VO ego-motion. "
      "Resumable (re-run the same command after an interruption); items whose inputs changed "
      "are regenerated, the others kept");
  // Global options (--threads, --log-level) may also follow the subcommand.
  command->fallthrough();
  auto options = std::make_shared<PairsOptions>();
  BindFields(command, options.get());
  AddShardOption(command, &options->shard);
  SetExample(
      command,
      "bipm pairs /data/2014-12-09-13-21-02 --calib calib/robotcar/stereo_centre.yaml "
      "--out /data/pairs --policy robust --stride 2 --splits train=0.8,test=0.2 --threads 8");
  return {command, [=] {
            options->Validate();
            const PairsSummary summary = RunPairs(*options);
            for (const auto& line : summary.plan) std::cout << line << "\n";
            if (options->dry_run) {
              std::cout << "dry run: " << summary.plan.size() << " of " << summary.items
                        << " items would be (re)generated, " << summary.kept << " kept\n";
            } else {
              std::cout << summary.ToString() << "\n";
            }
            std::cout << std::flush;
          }};
}

}  // namespace

Command MakePairs(CLI::App& parent) { return RegisterPairs(parent); }
}  // namespace bipm::app
