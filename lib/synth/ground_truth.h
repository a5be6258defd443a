// Ground truth of a synthetic traversal, re-created exactly from synth.yaml
// (not resampled from the orthophoto), and renderers of the TRUE bird's-eye
// view of any frame on any BEV grid.
//
// gt/ layout (written by WriteGroundTruthFiles, ground_truth_writer.h; the
// objects/ masks by RunSynth, pipeline/synth.h):
//   poses.csv         timestamp,x,y,z,roll,pitch,yaw: world_from_vehicle of every frame
//   road_plane.yaml   height, pitch, roll of the true road plane (RoadPlane convention)
//   world.yaml        UTM georeference of the world frame
//   orthophoto.png    road albedo, BGR, north up: pixel (col c, row r) centre is
//                     world x = x_max - (r + 0.5) * resolution, y = y_min + (c + 0.5) * resolution
//   orthophoto.yaml   resolution, x_max, y_min, width, height, utm zone, origin northing/easting
//   markings.png      same georeference, 255 where paint covers >= half the pixel
//   bonnet_mask.png   image space, 255 where the ego bonnet covers a pixel
//   objects/<ts>.png  image space per frame, 255 where a ray of the pixel hit a moving object
#pragma once

#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "geometry/pose.h"
#include "geometry/road_plane.h"
#include "synth/scene.h"

namespace bipm {

namespace fs = std::filesystem;

struct SynthGroundTruth {
  fs::path traversal_dir;
  std::shared_ptr<const SynthScene> scene;
  std::vector<int64_t> timestamps;          // of every frame
  std::vector<Pose> world_from_vehicle;     // of every frame
  RoadPlane road_plane;                     // the true plane under the vehicle
  size_t FrameOf(int64_t timestamp) const;  // throws if not a frame
};

// Reads synth.yaml and re-creates the scene; checks it against gt/poses.csv.
SynthGroundTruth LoadSynthGroundTruth(const fs::path& traversal_dir);
// Same, straight from options (no files), e.g. for tests.
SynthGroundTruth MakeSynthGroundTruth(const SynthOptions& options);
// Same, around an existing scene (e.g. one with hand-placed objects).
SynthGroundTruth MakeSynthGroundTruth(std::shared_ptr<const SynthScene> scene);

// The true BEV of a frame: for each grid cell the road albedo (no objects, no
// lighting) at the road point the cell stands for, averaged over
// supersample x supersample points; CV_8UC3 BGR, rows x cols of the grid.
// `plane` places the grid relative to the vehicle (normally gt.road_plane).
// On a non-planar road each point is dropped along the plane normal onto the
// true surface (an orthographic top-down view).
cv::Mat RenderGroundTruthBev(const SynthGroundTruth& gt, size_t frame_index, const RoadPlane& plane,
                             const BevGrid& grid, int supersample = 2);
// CV_8UC1: 255 where paint covers at least half of the cell's samples.
cv::Mat RenderGroundTruthMarkingBev(const SynthGroundTruth& gt, size_t frame_index,
                                    const RoadPlane& plane, const BevGrid& grid,
                                    int supersample = 2);
// CV_8UC1: 255 where a moving object's footprint covers the cell centre at the frame's time.
cv::Mat RenderGroundTruthObjectBev(const SynthGroundTruth& gt, size_t frame_index,
                                   const RoadPlane& plane, const BevGrid& grid);
// Exact free share of the label frame's BEV cells over a set of views. The
// cells of `grid`, placed by `plane` under the vehicle at `label_frame`, stand
// for road points (on a slope: dropped along the plane normal onto the true
// surface). View j (frame view_frames[j], true pose and objects at its time)
// SEES a point when it projects in front of the camera into the raw image
// (inside [-0.5, width - 0.5) x [-0.5, height - 0.5)) and its ray does not
// cross the ego bonnet; it sees it FREE when the segment from the camera to
// the point meets no moving object's box (exact slab intersection with the
// renderer's boxes). *share (CV_8UC1) = round(255 * free / seeing), 0 where no
// view sees the cell; *views (optional, CV_8UC1) = seeing views, clamped to
// 255. Parallel over rows, deterministic.
void RenderGroundTruthFreeShare(const SynthGroundTruth& gt, size_t label_frame,
                                const std::vector<size_t>& view_frames, const RoadPlane& plane,
                                const BevGrid& grid, cv::Mat* share, cv::Mat* views = nullptr);
// The image-space object mask of a frame (gt/objects/<ts>.png); CV_8UC1.
cv::Mat LoadGroundTruthObjectMask(const SynthGroundTruth& gt, size_t frame_index);

// Orthophoto georeference (gt/orthophoto.yaml).
struct OrthophotoGeoreference {
  double resolution = 0.1, x_max = 0, y_min = 0;
  int width = 0, height = 0;
  // World (x north, y east) -> fractional pixel (u = col, v = row).
  Eigen::Vector2d PixelOf(double x, double y) const {
    return {(y - y_min) / resolution - 0.5, (x_max - x) / resolution - 0.5};
  }
};
OrthophotoGeoreference ReadOrthophotoGeoreference(const fs::path& yaml_path);
// Renders the orthophoto (BGR) and marking mask of a scene; the extent covers
// the drive with the options' margin.
void RenderOrthophoto(const SynthScene& scene, OrthophotoGeoreference* georeference, cv::Mat* bgr,
                      cv::Mat* markings);

}  // namespace bipm
