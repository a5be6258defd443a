// `bipm merge DATASET`: checks the shards of a sharded run and writes the
// dataset-level files (lib/pipeline/merge.h, docs/cluster.md).
#include <iostream>

#include "command.h"
#include "pipeline/merge.h"

namespace bipm::app {
namespace {

Command RegisterMerge(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "merge",
      "Merge the shards of `bipm pairs|ipm|eval --shard K/N` runs: check that every shard and item "
      "is "
      "there and consistent, then write the dataset-level files (byte-identical to an unsharded "
      "run). Exit code 3 and the shards to resubmit when incomplete");
  command->fallthrough();
  auto options = std::make_shared<MergeOptions>();
  auto dataset = std::make_shared<std::string>();
  command->add_option("DATASET", *dataset, "Output directory the shards wrote to")->required();
  command
      ->add_option("--shards", options->shards,
                   "Number of shards N (default: from the shard records)")
      ->capture_default_str();
  command->add_flag("--check", options->check_only, "Only check and report; write nothing");
  SetExample(command, "bipm merge /shared/pairs_night");
  return {command, [=] {
            options->dataset = *dataset;
            options->Validate();
            const MergeSummary summary = MergeStageShards(*options);
            std::cout << summary.ToString() << std::endl;
            // Distinct from errors (1): the run worked, the dataset is not complete.
            if (!summary.complete) std::exit(3);
          }};
}

}  // namespace

Command MakeMerge(CLI::App& parent) { return RegisterMerge(parent); }
}  // namespace bipm::app
