// The gt/ files of a synthetic traversal (layout: ground_truth.h), written
// from its scene: poses.csv, road_plane.yaml, world.yaml, orthophoto.png and
// .yaml, markings.png, bonnet_mask.png. The per-frame gt/objects/ masks are
// written with the frames (pipeline/synth.h).
#pragma once

#include <filesystem>

#include "synth/scene.h"

namespace bipm {

// Writes the files into gt_dir (which must exist), each atomically.
void WriteGroundTruthFiles(const SynthScene& scene, const std::filesystem::path& gt_dir);

}  // namespace bipm
