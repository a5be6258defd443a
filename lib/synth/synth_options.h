// Options of `bipm synth`: every knob of the synthetic RobotCar traversal in
// one struct, validated in one place and written verbatim into synth.yaml, so
// that the traversal (and its ground truth) can be re-created exactly.
//
// Frames: world = UTM grid frame shifted to the origin (x north, y east, z
// down, metres); vehicle = stereo camera frame (x forward, y right, z down).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace bipm {

struct SynthCameraOptions {
  int width = 1280;             // raw image width (pixels)
  int height = 960;             // raw image height (pixels)
  double frame_rate_hz = 16.0;  // frames per second
  // Intrinsics of the undistorted image; 0 = RobotCar stereo_narrow_left
  // (fx=fy=964.828979, cx=643.788025, cy=484.407990 at 1280x960) scaled to the size.
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  // Radial-tangential lens (OpenCV order); raw and undistorted share fx fy cx cy.
  double k1 = -0.10, k2 = 0.03, p1 = 0.0004, p2 = -0.0003, k3 = 0.0;
  int supersample = 2;  // rays per pixel along each axis (2 -> 2x2)
};

// The true road plane relative to the camera (RoadPlane convention).
struct SynthMountOptions {
  double height = 1.62;   // metres from the camera down to the road
  double pitch = -0.055;  // radians, negative = looking down at the road
  double roll = 0.008;    // radians
};

// The drive, as fractions of the duration so that every preset gets the same
// story: cruise, brake, stand still, accelerate, change lane.
struct SynthDriveOptions {
  int frames = 600;                            // number of camera frames
  int64_t start_timestamp = 1418381798000000;  // microseconds (UNIX time) of frame 0
  int chunk_frames = 250;                      // frames per chunk in stereo.timestamps
  double speed_start = 8.0;                    // m/s before the stop
  double speed_end = 12.0;                     // m/s after the stop
  double brake_start_fraction = 0.30;          // braking starts at this fraction of the duration
  double brake_fraction = 0.10;                // braking lasts this fraction
  double stop_fraction = 0.15;                 // standing still lasts this fraction
  double accelerate_fraction = 0.10;           // accelerating to speed_end lasts this fraction
  double lane_change_start_fraction = 0.72;    // the lane change starts here
  double lane_change_seconds = 3.0;            // and lasts this long (shortened to fit)
};

struct SynthRoadOptions {
  double start_heading = 0.0;          // radians from north, clockwise (0 = drive north)
  double curve_radius = 60.0;          // metres, radius of the two curves
  double lane_width = 3.5;             // metres
  bool markings = true;                // paint the markings (false: bare asphalt, kerbs, pavement)
  double asphalt_albedo = 0.30;        // mean reflectance of the asphalt (0..1)
  double texture_contrast = 0.35;      // relative amplitude of the asphalt texture (0 = flat)
  bool slope = false;                  // add a sloped segment (planar IPM failure case)
  double slope_grade = 0.06;           // rise per metre (positive = uphill)
  double slope_start_fraction = 0.80;  // where it starts, as a fraction of the drive length
  double slope_length = 60.0;          // metres, including the smooth transitions
};

struct SynthObjectOptions {
  // story: that many boxes of the scripted story (cars, vans, cyclists,
  // pedestrians); random: the expected number of random traffic objects (the
  // count is drawn in [count/2, 3*count/2]); 0 = none.
  int count = 0;
  // story: the scripted hard cases (docs/synth.md); random: kinds (cars, vans
  // and buses taller than the camera, cyclists, pedestrians), directions
  // (oncoming, same direction faster or slower, crossing, parked), speeds and
  // positions drawn from `seed`, never overlapping the ego vehicle.
  std::string traffic = "story";
};

struct SynthLightingOptions {
  bool night = false;                   // dark scene lit by the headlights
  double night_ambient = 0.035;         // ambient light at night (day = 1)
  double headlight_intensity = 1200.0;  // headlight intensity (irradiance at 1 m on the beam axis)
  double fog_distance = 400.0;   // metres; daytime haze 1 - exp(-range / fog_distance); 0 = none
  double exposure_jitter = 0.0;  // per-frame exposure noise (relative sigma, smoothed)
  double sudden_change_fraction = 0.5;  // when the sudden illumination change happens
  double sudden_change_gain = 1.0;      // scene illumination factor after it (1 = none)
  double adaptation_frames = 12.0;      // auto-exposure time constant after the change
};

struct SynthSensorOptions {
  double read_noise = 1.0;  // Gaussian read noise sigma in 8-bit levels
  double shot_noise = 0.3;  // shot noise: sigma = shot_noise * sqrt(level)
  double vignetting = 0.2;  // relative darkening at the image corners
};

// The ego bonnet: a flat patch below the camera, seen at the bottom of the image.
struct SynthBonnetOptions {
  bool enabled = true;
  double drop = 0.75;        // metres below the camera
  double front = 1.8;        // metres ahead of the camera at the centre
  double curvature = 0.30;   // front edge recedes by curvature * y^2
  double half_width = 0.95;  // metres
};

// Visual odometry error of vo/vo.csv (every frame-to-frame step; the errors
// accumulate along the chain like a real VO's); all zero gives the exact
// relative poses. gt/poses.csv always keeps the true poses.
struct SynthVoOptions {
  // Named level the numbers below came from (SetVoErrorLevel):
  // exact | realistic | strong | custom (informational once set; the
  // numbers rule). In a synth.yaml, `vo.level` sets every number the file
  // does not give.
  std::string level = "exact";
  double translation_noise = 0.0;  // metres (sigma per frame, each axis)
  double rotation_noise = 0.0;     // radians (sigma per frame, each axis)
  double scale_drift = 0.0;        // relative scale bias of every translation (0.005 = 0.5 %)
  double yaw_drift = 0.0;          // radians of yaw error per metre travelled
  // Rare larger jumps (VO glitches): with this probability per frame, the
  // step gets an extra translation of glitch_translation metres (random
  // direction) and rotation of glitch_rotation radians (random axis).
  double glitch_probability = 0.0;
  double glitch_translation = 0.0;
  double glitch_rotation = 0.0;
};

// The VO error levels: exact (all zero), realistic (0.5 % scale, 1 mm and
// 0.01 deg per frame), strong (1 %, 3 mm, 0.03 deg). Glitches and yaw drift
// are left as they are. Throws Error for another name.
void SetVoErrorLevel(const std::string& level, SynthVoOptions* vo);

struct SynthGeoOptions {
  double origin_latitude = 51.7520;   // degrees; the drive starts here
  double origin_longitude = -1.2577;  // degrees
  double origin_altitude = 60.0;      // metres of the road at the start
  double ins_rate_hz = 50.0;          // gps/ins.csv rate
  double gps_rate_hz = 5.0;           // gps/gps.csv rate
  double gps_noise = 0.0;             // metres, sigma of the GPS position noise
  // vehicle_from_ins written to extrinsics/ins.txt (RobotCar's values).
  std::array<double, 6> ins_extrinsics = {-1.7132, 0.1181, 1.1948, -0.0125, 0.0400, 0.0050};
};

struct SynthGtOptions {
  double orthophoto_resolution = 0.1;  // metres per orthophoto pixel
  double orthophoto_margin = 25.0;     // metres around the driven path
  int orthophoto_supersample = 2;      // samples per orthophoto pixel along each axis
  // Also write gt/rgb/<ts>.png: each frame's BGR image before mosaicing and
  // without sensor noise (the truth of a demosaicing measurement).
  bool rgb = false;
};

struct SynthOptions {
  std::string preset = "demo";  // the preset the options started from (informational)
  uint64_t seed = 1;            // every random choice derives from it
  SynthCameraOptions camera;
  SynthMountOptions mount;
  SynthDriveOptions drive;
  SynthRoadOptions road;
  SynthObjectOptions objects;
  SynthLightingOptions lighting;
  SynthSensorOptions sensor;
  SynthBonnetOptions bonnet;
  SynthVoOptions vo;
  SynthGeoOptions geo;
  SynthGtOptions gt;

  // Throws bipm::Error naming the first bad field.
  void Validate() const;
  // fx fy cx cy after resolving the 0 = "RobotCar scaled" defaults.
  std::array<double, 4> Intrinsics() const;
  double DurationSeconds() const { return drive.frames / camera.frame_rate_hz; }
  // drive.lane_change_seconds shortened to end before the drive does.
  double LaneChangeSeconds() const;
};

// test (320x240, 48 frames), demo (1280x960, 600 frames), night, dynamic.
SynthOptions SynthPreset(const std::string& name);

// YAML with one map per group (camera:, drive:, ...), every field present.
std::string SynthOptionsToYaml(const SynthOptions& options);
// Reads what SynthOptionsToYaml writes; missing fields keep the defaults of
// the preset named in the file; unknown fields are an InputError.
SynthOptions SynthOptionsFromYaml(const std::string& text, const std::string& file_name);

}  // namespace bipm
