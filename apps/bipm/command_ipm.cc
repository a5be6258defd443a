// `bipm ipm`: homography IPM images of every frame of a traversal.
#include <iostream>

#include "bev/homography.h"
#include "command.h"
#include "core/log.h"
#include "option_cli.h"
#include "pipeline/ipm.h"

namespace bipm::app {
namespace {

void PrintIpmSummary(const IpmOptions& options, const IpmSummary& summary) {
  if (options.bench) {
    std::printf(
        "bench: %d frames, %dx%d BEV, map %.1f ms; per frame (1 thread): decode+demosaic "
        "%.2f ms, anti-aliased IPM %.2f ms, point IPM %.2f ms, undistort+warp %.2f ms; "
        "MapPair %.2f ms\n",
        summary.frames_selected - static_cast<int>(summary.failures.size()), summary.bev_rows,
        summary.bev_cols, 1e3 * summary.map_seconds, summary.decode_ms, summary.ipm_ms,
        summary.point_ipm_ms, summary.undistort_warp_ms, summary.map_pair_ms);
    return;
  }
  if (options.print_only) return;
  const std::string out = options.out.string();
  if (options.shard.enabled()) {
    std::printf(
        "ipm shard %s: %d of the %d selected frames; run `bipm merge %s` after "
        "all shards\n",
        options.shard.ToString().c_str(), summary.frames_in_shard, summary.frames_selected,
        out.c_str());
  }
  std::printf("ipm: %d of %d frames written to %s (%zu skipped) in %.2f s, %.1f frames/s\n",
              summary.frames_written, summary.frames_in_shard, out.c_str(), summary.failures.size(),
              summary.seconds, summary.FramesPerSecond());
}

Command RegisterIpm(CLI::App& parent) {
  auto options = std::make_shared<IpmOptions>();
  CLI::App* c = parent.add_subcommand(
      "ipm", "Homography IPM (bird's-eye view) image and mask of every frame, plus homographies");
  BindFields(c, options.get());
  // Not a field: what the command prints after the run (and, without --out,
  // print_only), not how the library runs.
  auto print_homography = std::make_shared<bool>(false);
  c->add_flag("--print-homography", *print_homography,
              "Print image_from_bev (BEV pixel -> undistorted pixel, OpenCV 3x3 row-major); "
              "without --out, only print it");
  AddShardOption(c, &options->shard);
  SetExample(c,
             "bipm ipm /data/2014-12-09-13-21-02 --calib calib/robotcar/stereo_centre.yaml "
             "--models-dir /data/robotcar-sdk/models --out /tmp/ipm --every 10 --set "
             "road_plane.pitch=-0.05");
  return {c, [options, print_homography] {
            options->print_only = *print_homography && options->out.empty() && !options->bench;
            const IpmSummary summary = RunIpm(*options);
            if (*print_homography) {
              std::cout << DescribeHomography(summary.image_from_bev, summary.grid);
            }
            PrintIpmSummary(*options, summary);
          }};
}

}  // namespace

Command MakeIpm(CLI::App& parent) { return RegisterIpm(parent); }
}  // namespace bipm::app
