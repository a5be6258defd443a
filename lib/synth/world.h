// The static synthetic world: road centreline, cross-section (lanes, cycle
// lane, kerbs, pavement, verge), painted markings as exact geometric shapes
// in the road's (s, d) coordinates, and procedural asphalt texture. Every
// query is a pure function of the options, so the ground truth re-created
// from synth.yaml is exact.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "synth/road.h"
#include "synth/synth_options.h"

namespace bipm {

// Where the drive puts the world's features (arc lengths in metres).
struct RoadLayout {
  double drive_length = 100.0;  // metres driven from s = 0
  double stop_s = 50.0;         // arc length of the camera when the vehicle stands still
};

// A painted or surfaced shape in (s, d) coordinates.
struct RoadMarking {
  enum class Shape { kRect, kPolygon, kGlyph };
  Shape shape = Shape::kRect;
  bool paint = true;  // false: a surface (coloured asphalt, patch), not a marking
  Eigen::Vector3f colour_bgr{1, 1, 1};
  float s_min = 0, s_max = 0, d_min = 0, d_max = 0;  // bounds (the rectangle itself for kRect)
  std::vector<Eigen::Vector2f> polygon;              // convex, (s, d), for kPolygon
  int glyph = -1;                                    // glyph texture index, for kGlyph
  std::string name;                                  // e.g. "stop_line", "arrow"
};

// One albedo sample of the ground.
struct GroundSample {
  Eigen::Vector3f albedo_bgr{0, 0, 0};  // reflectance in [0, 1], BGR
  bool paint = false;                   // a painted marking covers this point
};

// What a ground point is made of, before texture: albedo = base * (1 +
// fine_weight * fine + coarse_weight * coarse) with the two texture noises.
struct SurfaceMaterial {
  Eigen::Vector3f base_bgr{0, 0, 0};
  float fine_weight = 0, coarse_weight = 0;
  bool paint = false;
};

// Multi-octave tileable noise with a mip pyramid, sampled trilinearly.
class NoiseTile {
 public:
  explicit NoiseTile(uint64_t seed, int size_log2 = 10);
  // (u, v) in level-0 texels (wraps); level = log2 of the footprint in texels.
  float Sample(float u, float v, float level) const;

 private:
  float Bilinear(int level, float u, float v) const;
  std::vector<std::vector<float>> levels_;
  std::vector<int> sizes_;
};

class SynthWorld {
 public:
  SynthWorld(const SynthOptions& options, const RoadLayout& layout);

  const RoadCentreline& road() const { return *road_; }
  const RoadLayout& layout() const { return layout_; }
  const std::vector<RoadMarking>& markings() const { return markings_; }
  // Replaces every marking (tests use this for calibration targets).
  void SetMarkings(std::vector<RoadMarking> markings);

  // Albedo of the ground at world (x, y); footprint = size in metres of the
  // area one sample stands for (selects the texture's mip level).
  GroundSample Shade(double x, double y, float footprint) const;
  // The two parts of Shade(): geometry (per sample, exact edges) and texture
  // (mip-filtered over `footprint`, so renderers evaluate it once per pixel).
  SurfaceMaterial Material(double s, double d) const;
  // True (and *out = the material) when the whole (s, d) box is one material:
  // inside one marking bucket without markings and one plain band of the
  // cross-section (asphalt, a kerb or the verge). Lets the renderer evaluate
  // a pixel's sub-samples once where nothing changes inside it.
  bool UniformMaterial(double s_min, double s_max, double d_min, double d_max,
                       SurfaceMaterial* out) const;
  Eigen::Vector2f Texture(double x, double y, float footprint) const;  // (fine, coarse)
  static GroundSample Compose(const SurfaceMaterial& material, const Eigen::Vector2f& texture);
  // Road surface z (down) at world (x, y).
  double SurfaceZ(double x, double y) const;

  // Lateral positions (d, metres, right positive) of the lane centres of the drive.
  double kerbside_lane_d() const { return -1.5 * lane_width_; }
  double inner_lane_d() const { return -0.5 * lane_width_; }
  double oncoming_lane_d() const { return 0.5 * lane_width_; }
  double cycle_lane_d() const { return -2 * lane_width_ - 0.75; }

 private:
  void AddMarkings(const SynthOptions& options);
  void IndexMarkings();
  bool Inside(const RoadMarking& m, float s, float d) const;
  int AddGlyph(const std::string& text);

  std::unique_ptr<RoadCentreline> road_;
  RoadLayout layout_;
  double lane_width_;
  float asphalt_albedo_, texture_contrast_;
  uint64_t seed_;
  std::vector<RoadMarking> markings_;
  std::vector<cv::Mat> glyphs_;
  // Markings overlapping each bucket of 1 m along s by 0.5 m across d (the
  // outermost d buckets extend to infinity), in drawing order.
  static constexpr double kBucketD0 = -16.0, kBucketDStep = 0.5;
  static constexpr int kBucketsD = 64;
  double bucket_s0_ = 0;
  int buckets_s_ = 0;
  std::vector<uint32_t> bucket_begin_;
  std::vector<uint32_t> bucket_items_;
  NoiseTile noise_;
};

}  // namespace bipm
