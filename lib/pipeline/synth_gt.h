// `bipm synth-gt`: the true bird's-eye view of one frame of a synthetic
// traversal (albedo, marking mask or moving-object footprint), re-created
// from its synth.yaml by lib/synth's renderers (synth/ground_truth.h) and
// written as a PNG.
#pragma once

#include <filesystem>

#include "geometry/road_plane.h"

namespace bipm {

struct SynthGtImageOptions {
  enum class Image { kAlbedo, kMarkings, kObjects };
  std::filesystem::path traversal;  // required: a traversal written by `bipm synth`
  std::filesystem::path out;        // required: the PNG to write
  int frame = 0;                    // 0-based frame index
  BevGrid grid;                     // the BEV grid (validated by RunSynthGtImage)
  int supersample = 2;              // samples per cell along each axis (albedo, markings)
  Image image = Image::kAlbedo;     // albedo (BGR), markings (255 = paint) or objects mask
};

struct SynthGtImageSummary {
  int cols = 0, rows = 0;  // of the image written
};

// Throws Error for a bad grid or a frame out of range.
SynthGtImageSummary RunSynthGtImage(const SynthGtImageOptions& options);

}  // namespace bipm
