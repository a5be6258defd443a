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

// A field's inclusive numeric range; fields without one (strings, flags,
// seeds, or checked together with others in Validate) use kNoRange.
struct Range {
  double lo = 0.0, hi = 0.0;
  bool IsSet() const { return lo < hi; }
};
constexpr Range kNoRange{};

// One list of (group, key, field, range) drives the YAML writer and reader and
// the range checks, so none of them can disagree or miss a field.
template <typename Options, typename F>
void ForEachField(Options& o, F&& f) {
  f("", "preset", o.preset, kNoRange);
  f("", "seed", o.seed, kNoRange);
  f("camera", "width", o.camera.width, kNoRange);
  f("camera", "height", o.camera.height, kNoRange);
  f("camera", "frame_rate_hz", o.camera.frame_rate_hz, Range{0.5, 200});
  f("camera", "fx", o.camera.fx, Range{0.0, 1e5});
  f("camera", "fy", o.camera.fy, Range{0.0, 1e5});
  f("camera", "cx", o.camera.cx, Range{0.0, 1e5});
  f("camera", "cy", o.camera.cy, Range{0.0, 1e5});
  f("camera", "k1", o.camera.k1, Range{-0.5, 0.5});
  f("camera", "k2", o.camera.k2, Range{-0.5, 0.5});
  f("camera", "p1", o.camera.p1, Range{-0.02, 0.02});
  f("camera", "p2", o.camera.p2, Range{-0.02, 0.02});
  f("camera", "k3", o.camera.k3, Range{-0.5, 0.5});
  f("camera", "supersample", o.camera.supersample, Range{1, 8});
  f("mount", "height", o.mount.height, Range{0.3, 5.0});
  f("mount", "pitch", o.mount.pitch, Range{-0.5, 0.2});
  f("mount", "roll", o.mount.roll, Range{-0.2, 0.2});
  f("drive", "frames", o.drive.frames, Range{2, 200000});
  f("drive", "start_timestamp", o.drive.start_timestamp, kNoRange);
  f("drive", "chunk_frames", o.drive.chunk_frames, kNoRange);
  f("drive", "speed_start", o.drive.speed_start, Range{0.5, 40});
  f("drive", "speed_end", o.drive.speed_end, Range{0.5, 40});
  f("drive", "brake_start_fraction", o.drive.brake_start_fraction, Range{0, 1});
  f("drive", "brake_fraction", o.drive.brake_fraction, Range{0.01, 1});
  f("drive", "stop_fraction", o.drive.stop_fraction, Range{0, 1});
  f("drive", "accelerate_fraction", o.drive.accelerate_fraction, Range{0.01, 1});
  f("drive", "lane_change_start_fraction", o.drive.lane_change_start_fraction, Range{0, 1});
  f("drive", "lane_change_seconds", o.drive.lane_change_seconds, Range{0.1, 60});
  f("road", "start_heading", o.road.start_heading, Range{-2 * M_PI, 2 * M_PI});
  f("road", "curve_radius", o.road.curve_radius, Range{15, 10000});
  f("road", "lane_width", o.road.lane_width, Range{2.5, 5});
  f("road", "markings", o.road.markings, kNoRange);
  f("road", "asphalt_albedo", o.road.asphalt_albedo, Range{0.02, 0.9});
  f("road", "texture_contrast", o.road.texture_contrast, Range{0, 1});
  f("road", "slope", o.road.slope, kNoRange);
  f("road", "slope_grade", o.road.slope_grade, Range{-0.15, 0.15});
  f("road", "slope_start_fraction", o.road.slope_start_fraction, Range{0, 2});
  f("road", "slope_length", o.road.slope_length, Range{10, 1000});
  f("objects", "count", o.objects.count, Range{0, 64});
  f("objects", "traffic", o.objects.traffic, kNoRange);
  f("lighting", "night", o.lighting.night, kNoRange);
  f("lighting", "night_ambient", o.lighting.night_ambient, Range{0, 1});
  f("lighting", "headlight_intensity", o.lighting.headlight_intensity, Range{0, 1e4});
  f("lighting", "fog_distance", o.lighting.fog_distance, Range{0, 1e6});
  f("lighting", "exposure_jitter", o.lighting.exposure_jitter, Range{0, 0.5});
  f("lighting", "sudden_change_fraction", o.lighting.sudden_change_fraction, Range{0, 1});
  f("lighting", "sudden_change_gain", o.lighting.sudden_change_gain, Range{0.05, 5});
  f("lighting", "adaptation_frames", o.lighting.adaptation_frames, Range{0, 1e4});
  f("sensor", "read_noise", o.sensor.read_noise, Range{0, 50});
  f("sensor", "shot_noise", o.sensor.shot_noise, Range{0, 10});
  f("sensor", "vignetting", o.sensor.vignetting, Range{0, 0.9});
  f("bonnet", "enabled", o.bonnet.enabled, kNoRange);
  f("bonnet", "drop", o.bonnet.drop, Range{0.1, 3});
  f("bonnet", "front", o.bonnet.front, Range{0.1, 10});
  f("bonnet", "curvature", o.bonnet.curvature, Range{0, 10});
  f("bonnet", "half_width", o.bonnet.half_width, Range{0.1, 3});
  f("vo", "level", o.vo.level, kNoRange);
  f("vo", "translation_noise", o.vo.translation_noise, Range{0, 1});
  f("vo", "rotation_noise", o.vo.rotation_noise, Range{0, 0.1});
  f("vo", "scale_drift", o.vo.scale_drift, Range{-0.5, 0.5});
  f("vo", "yaw_drift", o.vo.yaw_drift, Range{-0.01, 0.01});
  f("vo", "glitch_probability", o.vo.glitch_probability, Range{0, 1});
  f("vo", "glitch_translation", o.vo.glitch_translation, Range{0, 5});
  f("vo", "glitch_rotation", o.vo.glitch_rotation, Range{0, 0.5});
  f("geo", "origin_latitude", o.geo.origin_latitude, Range{-80, 84});
  f("geo", "origin_longitude", o.geo.origin_longitude, Range{-180, 180});
  f("geo", "origin_altitude", o.geo.origin_altitude, Range{-500, 9000});
  f("geo", "ins_rate_hz", o.geo.ins_rate_hz, Range{1, 1000});
  f("geo", "gps_rate_hz", o.geo.gps_rate_hz, Range{0.1, 100});
  f("geo", "gps_noise", o.geo.gps_noise, Range{0, 100});
  f("geo", "ins_extrinsics", o.geo.ins_extrinsics, kNoRange);
  f("gt", "orthophoto_resolution", o.gt.orthophoto_resolution, Range{0.01, 2});
  f("gt", "orthophoto_margin", o.gt.orthophoto_margin, Range{1, 500});
  f("gt", "orthophoto_supersample", o.gt.orthophoto_supersample, Range{1, 8});
  f("gt", "rgb", o.gt.rgb, kNoRange);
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

namespace {

void CheckCamera(const SynthOptions& o) {
  const SynthCameraOptions& camera = o.camera;
  BIPM_CHECK(camera.width >= 16 && camera.width <= 4096 && camera.width % 2 == 0,
             "synth option camera.width must be even and in [16, 4096], got ", camera.width);
  BIPM_CHECK(camera.height >= 16 && camera.height <= 4096 && camera.height % 2 == 0,
             "synth option camera.height must be even and in [16, 4096], got ", camera.height);
  const auto k = o.Intrinsics();
  BIPM_CHECK(k[2] > 0 && k[2] < camera.width - 1 && k[3] > 0 && k[3] < camera.height - 1,
             "synth option camera.cx/cy must lie inside the image");
  // The lens must stay monotonic out to the image corners, or a raw pixel has no ray.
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

void CheckDriveSchedule(const SynthOptions& o) {
  const SynthDriveOptions& drive = o.drive;
  BIPM_CHECK(drive.start_timestamp >= 0 && drive.start_timestamp < (int64_t{1} << 60),
             "synth option drive.start_timestamp must be >= 0");
  BIPM_CHECK(drive.chunk_frames >= 1, "synth option drive.chunk_frames must be >= 1");
  BIPM_CHECK(
      drive.brake_start_fraction + drive.brake_fraction + drive.stop_fraction +
              drive.accelerate_fraction <=
          1.0 + 1e-9,
      "synth options drive.*_fraction: brake start + brake + stop + accelerate must be <= 1");
  // Lateral motion while standing still would need a sideways-sliding car.
  const double stop0 = drive.brake_start_fraction + drive.brake_fraction;
  const double stop1 = stop0 + drive.stop_fraction;
  const double lc0 = drive.lane_change_start_fraction;
  const double lc1 = lc0 + o.LaneChangeSeconds() / o.DurationSeconds();
  BIPM_CHECK(lc1 <= stop0 + 1e-9 || lc0 >= stop1 - 1e-9 || drive.stop_fraction == 0.0,
             "synth options drive.lane_change_*: the lane change overlaps the stop");
}

void CheckChoices(const SynthOptions& o) {
  BIPM_CHECK(o.preset == "test" || o.preset == "demo" || o.preset == "night" ||
                 o.preset == "dynamic" || o.preset == "custom",
             "synth option preset must be test|demo|night|dynamic|custom, got '", o.preset, "'");
  BIPM_CHECK(o.objects.traffic == "story" || o.objects.traffic == "random",
             "synth option objects.traffic must be story|random, got '", o.objects.traffic, "'");
  BIPM_CHECK(o.vo.level == "exact" || o.vo.level == "realistic" || o.vo.level == "strong" ||
                 o.vo.level == "custom",
             "synth option vo.level must be exact|realistic|strong|custom, got '", o.vo.level, "'");
}

void CheckInsExtrinsics(const SynthGeoOptions& geo) {
  for (int i = 0; i < 3; ++i) CheckRange(geo.ins_extrinsics[i], -20, 20, "geo.ins_extrinsics xyz");
  for (int i = 3; i < 6; ++i)
    CheckRange(geo.ins_extrinsics[i], -M_PI, M_PI, "geo.ins_extrinsics rpy");
}

}  // namespace

void SynthOptions::Validate() const {
  CheckChoices(*this);
  ForEachField(*this, [](const char* group, const char* key, const auto& value, Range range) {
    using T = std::decay_t<decltype(value)>;
    if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
      if (range.IsSet()) {
        const std::string name = *group ? Concat(group, ".", key) : std::string(key);
        CheckRange(static_cast<double>(value), range.lo, range.hi, name.c_str());
      }
    }
  });
  CheckCamera(*this);
  CheckDriveSchedule(*this);
  CheckInsExtrinsics(geo);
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
  ForEachField(options, [&](const char* g, const char* key, const auto& value, Range) {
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
  ForEachField(options, [&](const char* g, const char* key, auto& value, Range) {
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
