// `bipm synth-gt`: the true bird's-eye view of one frame of a synthetic
// traversal (albedo, marking mask or moving-object footprint), re-created
// from its synth.yaml by lib/synth's renderers (synth/ground_truth.h) and
// written as a PNG.
#pragma once

#include <array>
#include <filesystem>

#include "core/option_fields.h"
#include "geometry/road_plane.h"

namespace bipm {

struct SynthGtImageOptions {
  enum class Image { kAlbedo, kMarkings, kObjects };
  std::filesystem::path traversal;  // required: a traversal written by `bipm synth`
  std::filesystem::path out;        // required: the PNG to write
  int frame = 0;                    // 0-based frame index
  // The BEV grid: x_min x_max y_min y_max resolution (BevGrid's defaults).
  std::array<double, 5> grid = GridValues(BevGrid{});
  int supersample = 2;    // samples per cell along each axis (albedo, markings)
  bool markings = false;  // the marking mask (255 = paint) instead of the albedo
  bool objects = false;   // the moving-object footprint mask (before markings)

  template <typename V>
  void VisitFields(V&& visit) {
    constexpr FieldRole kRecord = FieldRole::kRecord;
    visit(Field("traversal", traversal, "Traversal directory written by `bipm synth`")
              .Flag("traversal")
              .Required()
              .Role(kRecord));
    visit(Field("out", out, "Output PNG").Required().Role(kRecord));
    visit(Field("frame", frame, "Frame index (0-based)").Range(0, 1e9));
    visit(Field("grid", grid, "BEV grid: x_min x_max y_min y_max resolution"));
    visit(Field("supersample", supersample, "Samples per cell along each axis").Range(1, 16));
    visit(
        Field("markings", markings, "Write the marking mask (255 = paint) instead of the albedo"));
    visit(Field("objects", objects, "Write the moving-object footprint mask instead"));
  }

  // Throws Error naming the bad option (the grid's check included).
  void Validate() const;
  BevGrid Grid() const;
  Image image() const;
  static std::array<double, 5> GridValues(const BevGrid& g) {
    return {g.x_min, g.x_max, g.y_min, g.y_max, g.resolution};
  }
};

struct SynthGtImageSummary {
  int cols = 0, rows = 0;  // of the image written
};

// Throws Error for bad options or a frame out of range.
SynthGtImageSummary RunSynthGtImage(const SynthGtImageOptions& options);

}  // namespace bipm
