#include "pipeline/synth_gt.h"

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/files.h"
#include "synth/ground_truth.h"

namespace bipm {

BevGrid SynthGtImageOptions::Grid() const {
  BevGrid g;
  g.x_min = grid[0];
  g.x_max = grid[1];
  g.y_min = grid[2];
  g.y_max = grid[3];
  g.resolution = grid[4];
  return g;
}

SynthGtImageOptions::Image SynthGtImageOptions::image() const {
  return objects ? Image::kObjects : markings ? Image::kMarkings : Image::kAlbedo;
}

void SynthGtImageOptions::Validate() const {
  ValidateFields(*this, "synth-gt");
  try {
    Grid().Validate();
  } catch (const Error& e) {
    throw Error(Concat("synth-gt: --grid: ", e.what()));
  }
}

SynthGtImageSummary RunSynthGtImage(const SynthGtImageOptions& options) {
  options.Validate();
  const BevGrid grid = options.Grid();
  const SynthGroundTruth gt = LoadSynthGroundTruth(options.traversal);
  BIPM_CHECK(static_cast<size_t>(options.frame) < gt.timestamps.size(), "synth-gt: frame ",
             options.frame, " out of range (", gt.timestamps.size(), " frames)");
  cv::Mat image;
  switch (options.image()) {
    case SynthGtImageOptions::Image::kObjects:
      image = RenderGroundTruthObjectBev(gt, options.frame, gt.road_plane, grid);
      break;
    case SynthGtImageOptions::Image::kMarkings:
      image =
          RenderGroundTruthMarkingBev(gt, options.frame, gt.road_plane, grid, options.supersample);
      break;
    case SynthGtImageOptions::Image::kAlbedo:
      image = RenderGroundTruthBev(gt, options.frame, gt.road_plane, grid, options.supersample);
      break;
  }
  std::vector<uint8_t> bytes;
  BIPM_CHECK(cv::imencode(".png", image, bytes), "cannot encode ", options.out.string());
  WriteFileAtomic(options.out, bytes.data(), bytes.size());
  return {image.cols, image.rows};
}

}  // namespace bipm
