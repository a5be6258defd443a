// The BEV sampling map: for every BEV cell, where to read the RAW (demosaiced,
// still distorted) image, whether the cell is seen at all, and how many image
// pixels it covers. It composes the plane homography with the lens model so the
// raw image is interpolated once (not undistorted first and warped second).
//
// Build a BevMapper once per calibration (it tabulates the lens), then ask it
// for the frame's own map (Map) or for the map of frame i's grid in frame j's
// image (MapPair) as often as needed; both are parallel (TBB) and cost about
// one pass over the grid.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "camera/camera_model.h"
#include "core/option_fields.h"
#include "geometry/pose.h"
#include "geometry/road_plane.h"

namespace bipm {

// Undistorted pixel -> raw pixel, tabulated at integer undistorted pixels and
// interpolated bilinearly (exactly what LutCameraModel does with the SDK LUT,
// and a fast stand-in for the OpenCV polynomial).
class LensTable {
 public:
  // margin: extra undistorted pixels tabulated around the image (useful for
  // OpenCV models, whose raw image reaches beyond the undistorted frame; the
  // SDK LUT has no values there).
  explicit LensTable(const CameraModel& camera, int margin = 0);
  // false where the table has no value (outside it, or a lens hole).
  bool Lookup(double u, double v, float* raw_x, float* raw_y) const {
    const double tu = u + margin_, tv = v + margin_;
    if (!(tu >= 0.0 && tv >= 0.0 && tu <= table_width_ - 1 && tv <= table_height_ - 1))
      return false;
    int u0 = static_cast<int>(tu), v0 = static_cast<int>(tv);
    if (u0 > table_width_ - 2) u0 = table_width_ - 2;
    if (v0 > table_height_ - 2) v0 = table_height_ - 2;
    const float a = static_cast<float>(tu - u0), b = static_cast<float>(tv - v0);
    const float* p0 = &xy_[2 * (static_cast<size_t>(v0) * table_width_ + u0)];
    const float* p1 = p0 + 2 * static_cast<size_t>(table_width_);
    const float x = (1 - b) * ((1 - a) * p0[0] + a * p0[2]) + b * ((1 - a) * p1[0] + a * p1[2]);
    const float y = (1 - b) * ((1 - a) * p0[1] + a * p0[3]) + b * ((1 - a) * p1[1] + a * p1[3]);
    if (!(x == x) || !(y == y)) return false;  // NaN marks a missing entry
    *raw_x = x;
    *raw_y = y;
    return true;
  }
  int margin() const { return margin_; }

 private:
  int margin_, table_width_, table_height_;
  std::vector<float> xy_;  // interleaved raw (x, y); NaN where undefined
};

// Why a cell is not valid; kValid otherwise.
enum class CellStatus : uint8_t {
  kValid = 0,
  kBehindCamera = 1,  // depth <= min_depth, or the camera is below the plane
  kOutsideLens = 2,   // undistorted position outside the lens table
  kOutsideImage = 3,  // raw position outside the raw image
  kEgoVehicle = 4,    // raw position on the ego-vehicle mask
};

struct BevMapOptions {
  // Anti-aliasing: choose the mip level from the footprint's minor axis and
  // take up to this many taps along its major axis (1 = isotropic mip level
  // from the major axis). Default 8.
  int max_anisotropy = 8;
  // Mip levels the sampler may use (level 0 = the raw image). Default 7
  // (1280 -> 20 px), i.e. footprints up to 64 raw pixels wide.
  int max_levels = 7;
  // Added to the mip level (log2 units). Reading a box-filtered level
  // bilinearly blurs more than a box as wide as the footprint (-0.79 =
  // log2(1/sqrt(3)) would match the variances); -0.5 keeps the near field
  // sharper while still removing > 90 % of the aliasing of a one-pixel
  // checkerboard (tests/bev/sampler_test.cc). Default -0.5.
  double mip_bias = -0.5;
  // false: plain bilinear point sampling of the raw image (no prefilter).
  bool anti_alias = true;
  // Cells closer than this depth (metres along the optical axis) are invalid.
  // Default 0.1.
  double min_depth = 0.1;
  // Extra undistorted pixels the lens table covers (OpenCV models). Default 0.
  int lens_margin = 0;
  void Validate() const;
  // The one list of these fields (core/option_fields.h).
  template <typename V>
  void VisitFields(V&& visit) {
    visit(Field("anti_alias", anti_alias, "Anti-aliased (mip-mapped, anisotropic) sampling")
              .Flag("--no-anti-alias"));
    visit(Field("max_anisotropy", max_anisotropy, "Taps along a footprint's major axis")
              .Range(1, 64));
    visit(Field("max_levels", max_levels, "Mip levels the sampler may use").Range(1, 16));
    visit(Field("mip_bias", mip_bias, "Added to the mip level (log2 units)").Range(-4, 4));
    visit(Field("min_depth", min_depth, "Cells closer than this depth (m) are invalid")
              .OpenRange(0, 1e6));
    visit(Field("lens_margin", lens_margin, "Extra undistorted pixels of the lens table")
              .Range(0, 4096));
  }
};

// Per BEV cell (row r, col c), all matrices rows x cols.
struct BevSamplingMap {
  int rows = 0, cols = 0;
  int image_width = 0, image_height = 0;                     // raw image size it samples
  Eigen::Matrix3d image_from_bev = Eigen::Matrix3d::Zero();  // undistorted, see homography.h
  cv::Mat raw_x, raw_y;  // CV_32FC1 raw pixel position of the cell centre; -1 where invalid
  cv::Mat valid;         // CV_8UC1 255 where the cell is seen, else 0
  cv::Mat status;        // CV_8UC1 CellStatus
  // CV_32FC1 sampling density: sqrt(|det J|) of the BEV->raw map, raw pixels
  // per BEV pixel (> 1: the cell covers several image pixels); 0 where invalid.
  cv::Mat density;
  // CV_32FC4 anti-aliasing footprint per cell: (mip level, step_x, step_y,
  // taps); taps are at raw + (k - (taps - 1) / 2) * step, k = 0..taps-1.
  cv::Mat footprint;
  int valid_count = 0;
  // Mip levels the sampler needs for this map (1 + the highest level used).
  int levels_needed = 1;
};

// The sampler's footprint (mip level, step_x, step_y, taps) of a cell whose
// BEV -> raw Jacobian has the columns a = d raw / d col and b = d raw / d row
// (what FinishCell computes from neighbouring cells); *density (may be null)
// = sqrt(|det J|). For callers that sample with footprints of their own
// (lib/bev/view_refine.cc: a view filtered to another view's footprint).
cv::Vec4f CellFootprint(double ax, double ay, double bx, double by, const BevMapOptions& options,
                        float* density = nullptr);

class BevMapper {
 public:
  // ego_mask: raw-image-sized CV_8UC1, nonzero = ego vehicle (may be empty).
  BevMapper(std::shared_ptr<const CameraModel> camera, const Pose& vehicle_from_camera,
            const RoadPlane& plane, const BevGrid& grid, cv::Mat ego_mask = cv::Mat(),
            const BevMapOptions& options = BevMapOptions());

  // The frame's own grid in its own image.
  BevSamplingMap Map() const { return MapPair(Pose::Identity()); }
  // Frame i's grid (road plane fixed in the world) in the raw image of frame j.
  BevSamplingMap MapPair(const Pose& vehicle_j_from_vehicle_i) const;
  // Same, reusing the buffers of *map (no allocation when sizes match).
  void MapPair(const Pose& vehicle_j_from_vehicle_i, BevSamplingMap* map) const;
  // Any homography from BEV pixel to undistorted pixel whose third output
  // coordinate is the depth in metres (as those of homography.h return).
  void MapHomography(const Eigen::Matrix3d& image_from_bev, bool camera_above_plane,
                     BevSamplingMap* map) const;

  // The building blocks of MapHomography, for callers that map only some cells
  // (lib/bev/label_builder.h). MapHomography is made of them, so a cell gets
  // the same bits whichever way it is mapped.
  //
  // Columns [*c0, *c1) of row r outside which no cell can have a raw position
  // (depth <= min_depth, or undistorted position outside the lens table),
  // solved exactly from the row's linear homography and widened by two
  // columns against rounding. False when the row has no such column.
  bool RowColumnRange(const Eigen::Matrix3d& image_from_bev, bool camera_above_plane, int r,
                      int* c0, int* c1) const;
  // Pass 1 for columns [c0, c1) of row r: raw position of each cell, NaN where
  // it has none; status (may be null) kValid, kBehindCamera or kOutsideLens.
  void MapRow(const Eigen::Matrix3d& image_from_bev, bool camera_above_plane, int r, int c0, int c1,
              float* raw_x, float* raw_y, uint8_t* status) const;
  // Pass 2 for cell c of a row whose pass-1 positions are px/py (indexed by
  // column, NaN where none), with the rows above and below (null at the grid
  // edge). For a cell with a position: kValid with *density and *footprint
  // set, or kOutsideImage / kEgoVehicle. With vote_footprint, also the
  // footprint of a vote_scale x vote_scale block of cells around it (the
  // robust policy's vote samples, stitch.h).
  CellStatus FinishCell(const float* px, const float* py, const float* px_up, const float* py_up,
                        const float* px_down, const float* py_down, int c, float* density,
                        cv::Vec4f* footprint, float vote_scale = 1.f,
                        cv::Vec4f* vote_footprint = nullptr) const;

  // kValid when a raw position (NaN = none) lies in the image and off the
  // ego mask, else kOutsideImage or kEgoVehicle (FinishCell's first test).
  CellStatus RawPointStatus(float x, float y) const;
  bool RawPointVisible(float x, float y) const {
    return RawPointStatus(x, y) == CellStatus::kValid;
  }

  const CameraModel& camera() const { return *camera_; }
  const BevGrid& grid() const { return grid_; }
  const RoadPlane& plane() const { return plane_; }
  const Pose& vehicle_from_camera() const { return vehicle_from_camera_; }
  const BevMapOptions& options() const { return options_; }

 private:
  std::shared_ptr<const CameraModel> camera_;
  Pose vehicle_from_camera_;
  RoadPlane plane_;
  BevGrid grid_;
  cv::Mat ego_mask_;
  BevMapOptions options_;
  std::shared_ptr<const LensTable> lens_;
};

}  // namespace bipm
