#include "synth/synth_options.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>

#include "core/error.h"

namespace bipm {
namespace {

// One list of (group, key, field) drives the YAML writer and reader, so the
// two can never disagree.
template <typename Options, typename F>
void ForEachField(Options& o, F&& f) {
  f("", "preset", o.preset);
  f("", "seed", o.seed);
  f("camera", "width", o.camera.width);
  f("camera", "height", o.camera.height);
  f("camera", "frame_rate_hz", o.camera.frame_rate_hz);
  f("camera", "fx", o.camera.fx);
  f("camera", "fy", o.camera.fy);
  f("camera", "cx", o.camera.cx);
  f("camera", "cy", o.camera.cy);
  f("camera", "k1", o.camera.k1);
  f("camera", "k2", o.camera.k2);
  f("camera", "p1", o.camera.p1);
  f("camera", "p2", o.camera.p2);
  f("camera", "k3", o.camera.k3);
  f("camera", "supersample", o.camera.supersample);
  f("mount", "height", o.mount.height);
  f("mount", "pitch", o.mount.pitch);
  f("mount", "roll", o.mount.roll);
  f("drive", "frames", o.drive.frames);
  f("drive", "start_timestamp", o.drive.start_timestamp);
  f("drive", "chunk_frames", o.drive.chunk_frames);
  f("drive", "speed_start", o.drive.speed_start);
  f("drive", "speed_end", o.drive.speed_end);
  f("drive", "brake_start_fraction", o.drive.brake_start_fraction);
  f("drive", "brake_fraction", o.drive.brake_fraction);
  f("drive", "stop_fraction", o.drive.stop_fraction);
  f("drive", "accelerate_fraction", o.drive.accelerate_fraction);
  f("drive", "lane_change_start_fraction", o.drive.lane_change_start_fraction);
  f("drive", "lane_change_seconds", o.drive.lane_change_seconds);
  f("road", "start_heading", o.road.start_heading);
  f("road", "curve_radius", o.road.curve_radius);
  f("road", "lane_width", o.road.lane_width);
  f("road", "markings", o.road.markings);
  f("road", "asphalt_albedo", o.road.asphalt_albedo);
  f("road", "texture_contrast", o.road.texture_contrast);
  f("road", "slope", o.road.slope);
  f("road", "slope_grade", o.road.slope_grade);
  f("road", "slope_start_fraction", o.road.slope_start_fraction);
  f("road", "slope_length", o.road.slope_length);
  f("objects", "count", o.objects.count);
  f("objects", "traffic", o.objects.traffic);
  f("lighting", "night", o.lighting.night);
  f("lighting", "night_ambient", o.lighting.night_ambient);
  f("lighting", "headlight_intensity", o.lighting.headlight_intensity);
  f("lighting", "fog_distance", o.lighting.fog_distance);
  f("lighting", "exposure_jitter", o.lighting.exposure_jitter);
  f("lighting", "sudden_change_fraction", o.lighting.sudden_change_fraction);
  f("lighting", "sudden_change_gain", o.lighting.sudden_change_gain);
  f("lighting", "adaptation_frames", o.lighting.adaptation_frames);
  f("sensor", "read_noise", o.sensor.read_noise);
  f("sensor", "shot_noise", o.sensor.shot_noise);
  f("sensor", "vignetting", o.sensor.vignetting);
  f("bonnet", "enabled", o.bonnet.enabled);
  f("bonnet", "drop", o.bonnet.drop);
  f("bonnet", "front", o.bonnet.front);
  f("bonnet", "curvature", o.bonnet.curvature);
  f("bonnet", "half_width", o.bonnet.half_width);
  f("vo", "level", o.vo.level);
  f("vo", "translation_noise", o.vo.translation_noise);
  f("vo", "rotation_noise", o.vo.rotation_noise);
  f("vo", "scale_drift", o.vo.scale_drift);
  f("vo", "yaw_drift", o.vo.yaw_drift);
  f("vo", "glitch_probability", o.vo.glitch_probability);
  f("vo", "glitch_translation", o.vo.glitch_translation);
  f("vo", "glitch_rotation", o.vo.glitch_rotation);
  f("geo", "origin_latitude", o.geo.origin_latitude);
  f("geo", "origin_longitude", o.geo.origin_longitude);
  f("geo", "origin_altitude", o.geo.origin_altitude);
  f("geo", "ins_rate_hz", o.geo.ins_rate_hz);
  f("geo", "gps_rate_hz", o.geo.gps_rate_hz);
  f("geo", "gps_noise", o.geo.gps_noise);
  f("geo", "ins_extrinsics", o.geo.ins_extrinsics);
  f("gt", "orthophoto_resolution", o.gt.orthophoto_resolution);
  f("gt", "orthophoto_margin", o.gt.orthophoto_margin);
  f("gt", "orthophoto_supersample", o.gt.orthophoto_supersample);
  f("gt", "rgb", o.gt.rgb);
}

void CheckRange(double value, double lo, double hi, const char* name) {
  BIPM_CHECK(std::isfinite(value) && value >= lo && value <= hi, "synth option ", name,
             " must be in [", lo, ", ", hi, "], got ", value);
}

template <typename T>
std::string FormatValue(const T& value) {
  std::ostringstream out;
  if constexpr (std::is_same_v<T, bool>) {
    out << (value ? "true" : "false");
  } else if constexpr (std::is_same_v<T, std::string>) {
    out << '"' << value << '"';
  } else if constexpr (std::is_floating_point_v<T>) {
    out << std::setprecision(17) << value;
  } else if constexpr (std::is_same_v<T, std::array<double, 6>>) {
    out << "[";
    for (size_t i = 0; i < value.size(); ++i)
      out << (i ? ", " : "") << std::setprecision(17) << value[i];
    out << "]";
  } else {
    out << value;
  }
  return out.str();
}

}  // namespace

std::array<double, 4> SynthOptions::Intrinsics() const {
  const double sx = camera.width / 1280.0, sy = camera.height / 960.0;
  // Scaling a pixel-centre coordinate: (c + 0.5) * s - 0.5.
  return {camera.fx > 0 ? camera.fx : 964.828979 * sx, camera.fy > 0 ? camera.fy : 964.828979 * sy,
          camera.cx > 0 ? camera.cx : (643.788025 + 0.5) * sx - 0.5,
          camera.cy > 0 ? camera.cy : (484.407990 + 0.5) * sy - 0.5};
}

double SynthOptions::LaneChangeSeconds() const {
  const double remaining = DurationSeconds() * (1.0 - drive.lane_change_start_fraction);
  return std::max(0.0, std::min(drive.lane_change_seconds, 0.9 * remaining));
}

void SynthOptions::Validate() const {
  BIPM_CHECK(preset == "test" || preset == "demo" || preset == "night" || preset == "dynamic" ||
                 preset == "custom",
             "synth option preset must be test|demo|night|dynamic|custom, got '", preset, "'");
  BIPM_CHECK(camera.width >= 16 && camera.width <= 4096 && camera.width % 2 == 0,
             "synth option camera.width must be even and in [16, 4096], got ", camera.width);
  BIPM_CHECK(camera.height >= 16 && camera.height <= 4096 && camera.height % 2 == 0,
             "synth option camera.height must be even and in [16, 4096], got ", camera.height);
  CheckRange(camera.frame_rate_hz, 0.5, 200, "camera.frame_rate_hz");
  for (double v : {camera.fx, camera.fy, camera.cx, camera.cy}) {
    CheckRange(v, 0.0, 1e5, "camera.fx/fy/cx/cy");
  }
  const auto k = Intrinsics();
  BIPM_CHECK(k[2] > 0 && k[2] < camera.width - 1 && k[3] > 0 && k[3] < camera.height - 1,
             "synth option camera.cx/cy must lie inside the image");
  for (double v : {camera.k1, camera.k2, camera.k3}) CheckRange(v, -0.5, 0.5, "camera.k1/k2/k3");
  for (double v : {camera.p1, camera.p2}) CheckRange(v, -0.02, 0.02, "camera.p1/p2");
  // The lens must stay monotonic out to the image corners, or a raw pixel has no ray.
  {
    const double rx = std::max(k[2], camera.width - 1 - k[2]) / k[0];
    const double ry = std::max(k[3], camera.height - 1 - k[3]) / k[1];
    const double r2max = (rx * rx + ry * ry) * 1.3;
    for (int i = 0; i <= 100; ++i) {
      const double r2 = r2max * i / 100.0;
      const double slope =
          1 + 3 * camera.k1 * r2 + 5 * camera.k2 * r2 * r2 + 7 * camera.k3 * r2 * r2 * r2;
      BIPM_CHECK(slope > 0.2, "synth option camera.k1/k2/k3: the lens folds back inside the image");
    }
  }
  BIPM_CHECK(camera.supersample >= 1 && camera.supersample <= 8,
             "synth option camera.supersample must be in [1, 8], got ", camera.supersample);
  CheckRange(mount.height, 0.3, 5.0, "mount.height");
  CheckRange(mount.pitch, -0.5, 0.2, "mount.pitch");
  CheckRange(mount.roll, -0.2, 0.2, "mount.roll");
  BIPM_CHECK(drive.frames >= 2 && drive.frames <= 200000,
             "synth option drive.frames must be in [2, 200000], got ", drive.frames);
  BIPM_CHECK(drive.start_timestamp >= 0 && drive.start_timestamp < (int64_t{1} << 60),
             "synth option drive.start_timestamp must be >= 0");
  BIPM_CHECK(drive.chunk_frames >= 1, "synth option drive.chunk_frames must be >= 1");
  CheckRange(drive.speed_start, 0.5, 40, "drive.speed_start");
  CheckRange(drive.speed_end, 0.5, 40, "drive.speed_end");
  CheckRange(drive.brake_start_fraction, 0, 1, "drive.brake_start_fraction");
  CheckRange(drive.brake_fraction, 0.01, 1, "drive.brake_fraction");
  CheckRange(drive.stop_fraction, 0, 1, "drive.stop_fraction");
  CheckRange(drive.accelerate_fraction, 0.01, 1, "drive.accelerate_fraction");
  BIPM_CHECK(
      drive.brake_start_fraction + drive.brake_fraction + drive.stop_fraction +
              drive.accelerate_fraction <=
          1.0 + 1e-9,
      "synth options drive.*_fraction: brake start + brake + stop + accelerate must be <= 1");
  CheckRange(drive.lane_change_start_fraction, 0, 1, "drive.lane_change_start_fraction");
  CheckRange(drive.lane_change_seconds, 0.1, 60, "drive.lane_change_seconds");
  {
    // Lateral motion while standing still would need a sideways-sliding car.
    const double stop0 = drive.brake_start_fraction + drive.brake_fraction;
    const double stop1 = stop0 + drive.stop_fraction;
    const double lc0 = drive.lane_change_start_fraction;
    const double lc1 = lc0 + LaneChangeSeconds() / DurationSeconds();
    BIPM_CHECK(lc1 <= stop0 + 1e-9 || lc0 >= stop1 - 1e-9 || drive.stop_fraction == 0.0,
               "synth options drive.lane_change_*: the lane change overlaps the stop");
  }
  CheckRange(road.start_heading, -2 * M_PI, 2 * M_PI, "road.start_heading");
  CheckRange(road.curve_radius, 15, 10000, "road.curve_radius");
  CheckRange(road.lane_width, 2.5, 5, "road.lane_width");
  CheckRange(road.asphalt_albedo, 0.02, 0.9, "road.asphalt_albedo");
  CheckRange(road.texture_contrast, 0, 1, "road.texture_contrast");
  CheckRange(road.slope_grade, -0.15, 0.15, "road.slope_grade");
  CheckRange(road.slope_start_fraction, 0, 2, "road.slope_start_fraction");
  CheckRange(road.slope_length, 10, 1000, "road.slope_length");
  BIPM_CHECK(objects.count >= 0 && objects.count <= 64,
             "synth option objects.count must be in [0, 64], got ", objects.count);
  BIPM_CHECK(objects.traffic == "story" || objects.traffic == "random",
             "synth option objects.traffic must be story|random, got '", objects.traffic, "'");
  CheckRange(lighting.night_ambient, 0, 1, "lighting.night_ambient");
  CheckRange(lighting.headlight_intensity, 0, 1e4, "lighting.headlight_intensity");
  CheckRange(lighting.fog_distance, 0, 1e6, "lighting.fog_distance");
  CheckRange(lighting.exposure_jitter, 0, 0.5, "lighting.exposure_jitter");
  CheckRange(lighting.sudden_change_fraction, 0, 1, "lighting.sudden_change_fraction");
  CheckRange(lighting.sudden_change_gain, 0.05, 5, "lighting.sudden_change_gain");
  CheckRange(lighting.adaptation_frames, 0, 1e4, "lighting.adaptation_frames");
  CheckRange(sensor.read_noise, 0, 50, "sensor.read_noise");
  CheckRange(sensor.shot_noise, 0, 10, "sensor.shot_noise");
  CheckRange(sensor.vignetting, 0, 0.9, "sensor.vignetting");
  CheckRange(bonnet.drop, 0.1, 3, "bonnet.drop");
  CheckRange(bonnet.front, 0.1, 10, "bonnet.front");
  CheckRange(bonnet.curvature, 0, 10, "bonnet.curvature");
  CheckRange(bonnet.half_width, 0.1, 3, "bonnet.half_width");
  CheckRange(vo.translation_noise, 0, 1, "vo.translation_noise");
  CheckRange(vo.rotation_noise, 0, 0.1, "vo.rotation_noise");
  CheckRange(vo.scale_drift, -0.5, 0.5, "vo.scale_drift");
  CheckRange(vo.yaw_drift, -0.01, 0.01, "vo.yaw_drift");
  BIPM_CHECK(vo.level == "exact" || vo.level == "realistic" || vo.level == "strong" ||
                 vo.level == "custom",
             "synth option vo.level must be exact|realistic|strong|custom, got '", vo.level, "'");
  CheckRange(vo.glitch_probability, 0, 1, "vo.glitch_probability");
  CheckRange(vo.glitch_translation, 0, 5, "vo.glitch_translation");
  CheckRange(vo.glitch_rotation, 0, 0.5, "vo.glitch_rotation");
  CheckRange(geo.origin_latitude, -80, 84, "geo.origin_latitude");
  CheckRange(geo.origin_longitude, -180, 180, "geo.origin_longitude");
  CheckRange(geo.origin_altitude, -500, 9000, "geo.origin_altitude");
  CheckRange(geo.ins_rate_hz, 1, 1000, "geo.ins_rate_hz");
  CheckRange(geo.gps_rate_hz, 0.1, 100, "geo.gps_rate_hz");
  CheckRange(geo.gps_noise, 0, 100, "geo.gps_noise");
  for (int i = 0; i < 3; ++i) CheckRange(geo.ins_extrinsics[i], -20, 20, "geo.ins_extrinsics xyz");
  for (int i = 3; i < 6; ++i)
    CheckRange(geo.ins_extrinsics[i], -M_PI, M_PI, "geo.ins_extrinsics rpy");
  CheckRange(gt.orthophoto_resolution, 0.01, 2, "gt.orthophoto_resolution");
  CheckRange(gt.orthophoto_margin, 1, 500, "gt.orthophoto_margin");
  BIPM_CHECK(gt.orthophoto_supersample >= 1 && gt.orthophoto_supersample <= 8,
             "synth option gt.orthophoto_supersample must be in [1, 8]");
}

void SetVoErrorLevel(const std::string& level, SynthVoOptions* vo) {
  constexpr double kDeg = M_PI / 180.0;
  if (level == "exact") {
    vo->scale_drift = 0.0;
    vo->translation_noise = 0.0;
    vo->rotation_noise = 0.0;
  } else if (level == "realistic") {
    vo->scale_drift = 0.005;
    vo->translation_noise = 0.001;
    vo->rotation_noise = 0.01 * kDeg;
  } else if (level == "strong") {
    vo->scale_drift = 0.01;
    vo->translation_noise = 0.003;
    vo->rotation_noise = 0.03 * kDeg;
  } else {
    throw Error("unknown VO error level '" + level + "' (expected exact|realistic|strong)");
  }
  vo->level = level;
}

SynthOptions SynthPreset(const std::string& name) {
  SynthOptions o;
  o.preset = name;
  // The demo drives with realistic VO error (0.5 % scale, 1 mm and 0.01 deg
  // per frame), as a real car's stereo VO is; its labels are built with the
  // refined chain (scripts/demo.sh). Tests choose their level explicitly.
  if (name == "demo") {
    SetVoErrorLevel("realistic", &o.vo);
    return o;
  }
  if (name == "test") {
    o.camera.width = 320;
    o.camera.height = 240;
    o.drive.frames = 48;
    o.drive.chunk_frames = 20;
    o.drive.lane_change_start_fraction = 0.66;
    o.drive.lane_change_seconds = 0.9;
    o.gt.orthophoto_resolution = 0.05;
    o.gt.orthophoto_margin = 15.0;
    return o;
  }
  if (name == "night") {
    o.lighting.night = true;
    o.sensor.read_noise = 2.5;
    o.sensor.shot_noise = 0.6;
    return o;
  }
  if (name == "dynamic") {
    o.objects.count = 8;
    o.lighting.exposure_jitter = 0.08;
    o.lighting.sudden_change_gain = 0.5;
    return o;
  }
  if (name == "custom") return o;
  throw Error("unknown synth preset '" + name + "' (expected test|demo|night|dynamic)");
}

std::string SynthOptionsToYaml(const SynthOptions& options) {
  std::ostringstream out;
  out << "# bipm synth options (validated); `bipm synth --config` reads this file back.\n";
  std::string group = "";
  ForEachField(options, [&](const char* g, const char* key, const auto& value) {
    if (group != g) {
      group = g;
      out << group << ":\n";
    }
    out << (group.empty() ? "" : "  ") << key << ": " << FormatValue(value) << "\n";
  });
  return out.str();
}

SynthOptions SynthOptionsFromYaml(const std::string& text, const std::string& file_name) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(file_name, e.mark.line + 1, Concat("not valid YAML: ", e.msg));
  }
  if (!root.IsMap()) throw InputError(file_name, "synth options must be a YAML map");
  SynthOptions options;
  if (root["preset"]) {
    try {
      options = SynthPreset(root["preset"].as<std::string>());
    } catch (const std::exception& e) {
      throw InputError(file_name, root["preset"].Mark().line + 1, e.what());
    }
  }
  // vo.level first: it sets every VO number the file does not give.
  if (root["vo"] && root["vo"].IsMap() && root["vo"]["level"]) {
    const YAML::Node node = root["vo"]["level"];
    try {
      const std::string level = node.as<std::string>();
      if (level != "custom") SetVoErrorLevel(level, &options.vo);
      options.vo.level = level;
    } catch (const std::exception& e) {
      throw InputError(file_name, node.Mark().line + 1,
                       Concat("bad value for vo.level: ", e.what()));
    }
  }
  std::map<std::string, std::set<std::string>> known;
  ForEachField(options, [&](const char* g, const char* key, auto& value) {
    known[g].insert(key);
    const YAML::Node node = *g ? root[g][key] : root[key];
    if (*g && root[g] && !root[g].IsMap()) {
      throw InputError(file_name, root[g].Mark().line + 1, Concat("'", g, "' must be a map"));
    }
    if (!node) return;
    try {
      value = node.as<std::decay_t<decltype(value)>>();
    } catch (const YAML::Exception& e) {
      throw InputError(file_name, node.Mark().line + 1,
                       Concat("bad value for ", *g ? std::string(g) + "." : "", key, ": ", e.msg));
    }
  });
  for (const auto& entry : root) {
    const std::string key = entry.first.as<std::string>();
    if (entry.second.IsMap()) {
      if (!known.count(key)) {
        throw InputError(file_name, entry.first.Mark().line + 1, "unknown group '" + key + "'");
      }
      for (const auto& sub : entry.second) {
        const std::string name = sub.first.as<std::string>();
        if (!known[key].count(name)) {
          throw InputError(file_name, sub.first.Mark().line + 1,
                           "unknown option '" + key + "." + name + "'");
        }
      }
    } else if (!known[""].count(key)) {
      throw InputError(file_name, entry.first.Mark().line + 1, "unknown option '" + key + "'");
    }
  }
  try {
    options.Validate();
  } catch (const Error& e) {
    throw InputError(file_name, e.what());
  }
  return options;
}

}  // namespace bipm
