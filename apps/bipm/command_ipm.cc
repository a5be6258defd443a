// `bipm ipm`: homography IPM images of every frame of a traversal.
#include <iostream>

#include "bev/homography.h"
#include "command.h"
#include "core/log.h"
#include "pipeline/ipm.h"

namespace bipm::app {
namespace {

struct IpmCli {
  std::string traversal, calib, out, models_dir, camera;
  std::vector<std::string> overrides;
  int every = 1;
  int64_t start = 0, end = 0;
  bool print_homography = false, no_anti_alias = false, bench = false, no_progress = false;
  ShardSpec shard;
};

Command RegisterIpm(CLI::App& parent) {
  auto cli = std::make_shared<IpmCli>();
  CLI::App* c = parent.add_subcommand(
      "ipm", "Homography IPM (bird's-eye view) image and mask of every frame, plus homographies");
  c->add_option("traversal", cli->traversal, "RobotCar traversal directory");
  c->add_option("--calib", cli->calib, "Calibration YAML (e.g. calib/robotcar/stereo_centre.yaml)")
      ->required();
  c->add_option("--out", cli->out, "Output directory (ipm/, mask/, homographies.csv, ipm.yaml)");
  c->add_option(
      "--set", cli->overrides,
      "Override one calibration value, key=value (repeatable), e.g. road_plane.pitch=-0.05");
  c->add_option(
      "--models-dir", cli->models_dir,
      "RobotCar SDK models directory (default: the calibration's, else <traversal>/models)");
  c->add_option("--camera", cli->camera,
                "Camera directory (default: the calibration's, stereo/centre)");
  c->add_option("--every", cli->every, "Use every N-th frame (default 1)")
      ->check(CLI::PositiveNumber);
  c->add_option("--start", cli->start, "First timestamp, microseconds (inclusive)");
  c->add_option("--end", cli->end, "Last timestamp, microseconds (inclusive)");
  c->add_flag("--print-homography", cli->print_homography,
              "Print image_from_bev (BEV pixel -> undistorted pixel, OpenCV 3x3 row-major); "
              "without --out, only print it");
  c->add_flag("--no-anti-alias", cli->no_anti_alias, "Point (bilinear) sampling, no mip prefilter");
  c->add_flag("--bench", cli->bench,
              "Time decoding and IPM per frame (single thread, nothing written)");
  c->add_flag("--no-progress", cli->no_progress, "No progress bar");
  AddShardOption(c, &cli->shard);
  SetExample(c,
             "bipm ipm /data/2014-12-09-13-21-02 --calib calib/robotcar/stereo_centre.yaml "
             "--models-dir /data/robotcar-sdk/models --out /tmp/ipm --every 10 --set "
             "road_plane.pitch=-0.05");
  return {
      c, [cli] {
        IpmOptions options;
        options.traversal = cli->traversal;
        options.calibration = cli->calib;
        options.out = cli->out;
        options.overrides = cli->overrides;
        options.models_dir = cli->models_dir;
        options.camera = cli->camera;
        options.every = cli->every;
        options.start = cli->start;
        options.end = cli->end;
        options.sampling.anti_alias = !cli->no_anti_alias;
        options.bench = cli->bench;
        options.progress = !cli->no_progress;
        options.shard = cli->shard;
        options.print_only = cli->print_homography && cli->out.empty() && !cli->bench;
        const IpmSummary summary = RunIpm(options);
        if (cli->print_homography) {
          std::cout << DescribeHomography(summary.image_from_bev, summary.grid);
        }
        if (options.bench) {
          std::printf(
              "bench: %d frames, %dx%d BEV, map %.1f ms; per frame (1 thread): decode+demosaic "
              "%.2f ms, anti-aliased IPM %.2f ms, point IPM %.2f ms, undistort+warp %.2f ms; "
              "MapPair %.2f ms\n",
              summary.frames_selected - static_cast<int>(summary.failures.size()), summary.bev_rows,
              summary.bev_cols, 1e3 * summary.map_seconds, summary.decode_ms, summary.ipm_ms,
              summary.point_ipm_ms, summary.undistort_warp_ms, summary.map_pair_ms);
        } else if (!options.print_only) {
          if (options.shard.enabled()) {
            std::printf(
                "ipm shard %s: %d of the %d selected frames; run `bipm merge %s` after "
                "all shards\n",
                options.shard.ToString().c_str(), summary.frames_in_shard, summary.frames_selected,
                cli->out.c_str());
          }
          std::printf("ipm: %d of %d frames written to %s (%zu skipped) in %.2f s, %.1f frames/s\n",
                      summary.frames_written, summary.frames_in_shard, cli->out.c_str(),
                      summary.failures.size(), summary.seconds, summary.FramesPerSecond());
        }
      }};
}

}  // namespace

Command MakeIpm(CLI::App& parent) { return RegisterIpm(parent); }
}  // namespace bipm::app
