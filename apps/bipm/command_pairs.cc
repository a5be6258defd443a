// `bipm pairs`: stitched BEV labels from future frames -> training pairs.
#include <array>
#include <iostream>

#include "command.h"
#include "dataset/pairs.h"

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
  auto traversals = std::make_shared<std::vector<std::string>>();
  auto policy = std::make_shared<std::string>("latest");
  auto no_exposure = std::make_shared<bool>(false);
  auto no_provenance = std::make_shared<bool>(false);
  auto no_gt = std::make_shared<bool>(false);
  auto no_progress = std::make_shared<bool>(false);
  auto crop = std::make_shared<std::vector<int>>();
  auto a_size = std::make_shared<std::vector<int>>();
  auto paths = std::make_shared<std::array<std::string, 5>>();
  command->add_option("TRAVERSAL", *traversals, "Traversal directories");
  command->add_option("--list", (*paths)[0], "Traversal list file (bipm manifest select output)");
  command->add_option("--root", (*paths)[1], "Directory holding the traversals of --list");
  command->add_option("--calib", (*paths)[2], "Calibration file (YAML, lib/bev format)")
      ->required();
  command->add_option("--models-dir", (*paths)[3], "Camera models directory override");
  command->add_option("--out", (*paths)[4], "Dataset directory")->required();
  command->add_option("--policy", *policy, "Fusion per cell: latest (paper) | best | robust")
      ->capture_default_str();
  command
      ->add_option("--robust-views", options->stitch.robust_views,
                   "Densest views per cell the robust policy combines")
      ->capture_default_str();
  command
      ->add_option("--robust-bin-seconds", options->stitch.robust_bin_seconds,
                   "The robust policy keeps one view per time bin of this length")
      ->capture_default_str();
  command->add_flag("--no-exposure-compensation", *no_exposure,
                    "Do not equalise the frames' brightness before stitching");
  command->add_option("--stride", options->stride, "A label at every N-th frame")
      ->capture_default_str();
  command
      ->add_option("--min-coverage", options->min_coverage,
                   "Skip labels covering less of the grid than this fraction")
      ->capture_default_str();
  command->add_option("--splits", options->splits, "Split fractions, e.g. train=0.8,test=0.2")
      ->capture_default_str();
  command->add_option("--tile-size", options->tile_size, "Geographic split tile size, metres")
      ->capture_default_str();
  command->add_option("--split-seed", options->split_seed, "Seed of the tile-to-split hash")
      ->capture_default_str();
  command->add_option("--max-frames", options->max_frames, "Candidate frames per label")
      ->capture_default_str();
  command->add_option("--max-seconds", options->max_seconds, "Candidate frames within this time")
      ->capture_default_str();
  command
      ->add_option("--min-motion", options->min_motion,
                   "Skip candidates that moved less than this (m) since the last one")
      ->capture_default_str();
  command->add_option("--crop", *crop, "Crop of the undistorted front image: X Y W H")->expected(4);
  command->add_option("--a-size", *a_size, "Front image size W H (multiples of 16)")->expected(2);
  command->add_flag("--no-provenance", *no_provenance, "Do not write <split>_provenance/");
  command->add_flag("--no-ground-truth", *no_gt, "Do not write <split>_gt/ for synthetic data");
  command
      ->add_option("--cache-frames", options->cache_frames,
                   "Decoded frames kept at most (0 = automatic)")
      ->capture_default_str();
  command->add_flag("--dry-run", options->dry_run,
                    "List the items that would be (re)generated; write nothing");
  command->add_flag("--no-progress", *no_progress, "No progress bar");
  AddShardOption(command, &options->shard);
  SetExample(
      command,
      "bipm pairs /data/2014-12-09-13-21-02 --calib calib/robotcar/stereo_centre.yaml "
      "--out /data/pairs --policy robust --stride 2 --splits train=0.8,test=0.2 --threads 8");
  return {command, [=] {
            for (const auto& t : *traversals) options->traversals.emplace_back(t);
            options->list_file = (*paths)[0];
            options->root = (*paths)[1];
            options->calibration = (*paths)[2];
            options->models_dir = (*paths)[3];
            options->out = (*paths)[4];
            options->stitch.policy = ParseFusionPolicy(*policy);
            options->stitch.exposure_compensation = !*no_exposure;
            options->write_provenance = !*no_provenance;
            options->write_ground_truth = !*no_gt;
            options->progress = !*no_progress;
            if (crop->size() == 4) {
              options->crop_x = (*crop)[0];
              options->crop_y = (*crop)[1];
              options->crop_width = (*crop)[2];
              options->crop_height = (*crop)[3];
            }
            if (a_size->size() == 2) {
              options->a_width = (*a_size)[0];
              options->a_height = (*a_size)[1];
            }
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
BIPM_REGISTER_COMMAND(40, RegisterPairs);
}  // namespace bipm::app
