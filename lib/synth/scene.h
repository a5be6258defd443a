// A synthetic traversal as a pure function of SynthOptions: the world, the
// drive (world_from_vehicle at any time), the moving objects, the lighting of
// every frame, and the renderer that turns a frame into a Bayer mosaic by
// intersecting every raw pixel's rays (through the lens model) with the road,
// the objects and the ego bonnet.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <vector>

#include "camera/camera_model.h"
#include "geometry/road_plane.h"
#include "synth/synth_options.h"
#include "synth/world.h"

namespace bipm {

// A moving box standing on the road; positions in road coordinates.
struct SynthObject {
  enum class Kind { kCar, kVan, kCyclist, kPedestrian, kBus };
  // How it moves relative to the ego (random traffic; the scripted story is kStory).
  enum class Motion { kStory, kOncoming, kSameFaster, kSameSlower, kCrossing, kParked };
  Kind kind = Kind::kCar;
  Motion motion = Motion::kStory;
  double s0 = 0, d0 = 0;                           // position at time 0 (s along, d right), metres
  double vs = 0, vd = 0;                           // velocity in m/s along s and d
  double length = 4.4, width = 1.8, height = 1.5;  // metres (length along its motion)
  Eigen::Vector3f colour_bgr{0.5f, 0.5f, 0.5f};
};

// An object at one instant: box [-l/2, l/2] x [-w/2, w/2] x [-h, 0] in its frame.
struct ObjectBox {
  Pose world_from_object = Pose::Identity();
  Eigen::Vector3d half_size{1, 1, 1};  // half length, half width, half height
  const SynthObject* object = nullptr;
};

// What RenderFrame produces.
struct RenderedFrame {
  cv::Mat mosaic;       // CV_8UC1 Bayer GBRG (what stereo/centre/<ts>.png holds)
  cv::Mat bgr;          // CV_8UC3, the same pixels before mosaicing (if requested)
  cv::Mat object_mask;  // CV_8UC1, 255 where any ray of the pixel hit a moving object

  // CV_8UC3, the pixels without sensor noise (exposure, vignetting and
  // quantisation as the mosaic; if requested): the truth for demosaicing.
  cv::Mat clean_bgr;
};

class SynthScene {
 public:
  // The ego vehicle's footprint in the vehicle frame (x forward of the camera,
  // y right), metres: random traffic keeps clear of it at every instant.
  static constexpr double kEgoFront = 2.2, kEgoRear = -2.8, kEgoHalfWidth = 0.95;

  explicit SynthScene(const SynthOptions& options);

  const SynthOptions& options() const { return options_; }
  const SynthWorld& world() const { return *world_; }
  // Tests replace the markings with calibration targets.
  SynthWorld& mutable_world() { return *world_; }
  const OpencvCameraModel& camera() const { return *camera_; }
  RoadPlane road_plane() const;

  size_t frame_count() const { return timestamps_.size(); }
  const std::vector<int64_t>& timestamps() const { return timestamps_; }
  // Seconds since frame 0 of an absolute timestamp.
  double TimeOf(int64_t timestamp) const;
  // world_from_vehicle at any time (before and after the drive it extrapolates
  // at constant speed, so INS samples around the frames are defined).
  Pose WorldFromVehicle(double t) const;
  Pose FrameWorldFromVehicle(size_t frame) const {
    return WorldFromVehicle(TimeOf(timestamps_[frame]));
  }
  // Drive state in road coordinates.
  double DriveS(double t) const;
  double DriveD(double t) const;

  const std::vector<SynthObject>& objects() const { return objects_; }
  // Replaces the moving objects (tests place hand-built boxes).
  void SetObjects(std::vector<SynthObject> objects) { objects_ = std::move(objects); }
  std::vector<ObjectBox> ObjectsAt(double t) const;
  // Image brightness factor of a frame (illumination change x exposure).
  double FrameBrightness(size_t frame) const { return brightness_[frame]; }

  // Renders one frame; with_bgr also fills out->bgr, with_clean_bgr out->clean_bgr.
  void RenderFrame(size_t frame, RenderedFrame* out, bool with_bgr = false,
                   bool with_clean_bgr = false) const;
  // 255 where the ego bonnet covers a pixel (any of its rays).
  cv::Mat BonnetMask() const;

 private:
  struct RayTable {
    std::vector<Eigen::Vector3f> rays;  // unit rays in the camera frame, S*S per pixel
    std::vector<uint8_t> bonnet;        // 1 where the ray hits the bonnet
    // On a flat road every frame sees the same road-frame geometry: a ray's
    // ground hit, range, haze, headlight and sky colour only move with the
    // vehicle's 2-D pose. The level table holds them per pixel (road-frame
    // axes: x forward, y right), so a frame only rotates and translates.
    struct LevelPixel {
      Eigen::Vector3f fixed_bgr{0, 0, 0};  // sky, bonnet and haze: the same in every frame
      Eigen::Vector2f mean_offset{0, 0};   // mean ground hit of its rays, metres from the camera
      float footprint = 0;                 // texture filter size (metres)
      uint32_t first = 0;                  // its ground rays in level_rays
      uint8_t ground_count = 0;
    };
    struct LevelRay {
      Eigen::Vector2f offset;  // ground hit relative to the pixel's mean_offset
      float weight;            // light * (1 - haze)
    };
    std::vector<LevelPixel> level;
    std::vector<LevelRay> level_rays;
  };
  const RayTable& Rays() const;
  // RenderFrame's work for one frame (scene.cc).
  class FrameRenderer;
  void BuildLevelTable(RayTable* table) const;
  void BuildObjects();
  void BuildRandomTraffic();
  void BuildLighting();

  SynthOptions options_;
  std::unique_ptr<SynthWorld> world_;
  std::unique_ptr<OpencvCameraModel> camera_;
  std::vector<int64_t> timestamps_;
  std::vector<SynthObject> objects_;
  std::vector<double> brightness_;
  // Drive profile (seconds, metres).
  double t_brake_ = 0, t_stop_ = 0, t_go_ = 0, t_cruise_ = 0;
  double s_brake_ = 0, s_stop_ = 0, s_cruise_ = 0;
  double t_lane_ = 0, lane_seconds_ = 0, d_from_ = 0, d_to_ = 0;
  mutable std::once_flag rays_once_;
  mutable std::unique_ptr<RayTable> rays_;
};

}  // namespace bipm
