#include "synth/robotcar_writer.h"

#include <GeographicLib/UTMUPS.hpp>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "core/files.h"
#include "synth/scene.h"
#include "synth/synth_random.h"

namespace bipm {
namespace {

std::string Format(const char* format, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), format, value);
  return buffer;
}

// Timestamps of a sensor at `rate_hz` from half a second before the first
// frame to half a second after the last.
std::vector<int64_t> SensorTimestamps(const SynthScene& scene, double rate_hz) {
  const auto& ts = scene.timestamps();
  const int64_t first = ts.front() - 500000, last = ts.back() + 500000;
  std::vector<int64_t> out;
  for (int64_t k = 0;; ++k) {
    const int64_t t = first + static_cast<int64_t>(std::llround(k * 1e6 / rate_hz));
    if (t > last) break;
    out.push_back(t);
  }
  return out;
}

}  // namespace

std::string SynthGeoreference::ZoneString() const { return std::to_string(zone) + band; }

SynthGeoreference MakeGeoreference(double latitude, double longitude, double altitude) {
  SynthGeoreference g;
  double x, y;
  GeographicLib::UTMUPS::Forward(latitude, longitude, g.zone, g.northern, x, y);
  g.origin_easting = x;
  g.origin_northing = y;
  g.origin_altitude = altitude;
  g.origin_latitude = latitude;
  g.origin_longitude = longitude;
  static const char kBands[] = "CDEFGHJKLMNPQRSTUVWXX";
  g.band = kBands[std::clamp(static_cast<int>(std::floor((latitude + 80.0) / 8.0)), 0, 20)];
  return g;
}

void SynthGeoreference::ToGeodetic(const Eigen::Vector3d& p, double* latitude, double* longitude,
                                   double* altitude, double* gamma) const {
  double g, k;
  GeographicLib::UTMUPS::Reverse(zone, northern, origin_easting + p.y(), origin_northing + p.x(),
                                 *latitude, *longitude, g, k);
  *altitude = origin_altitude - p.z();
  if (gamma) *gamma = g;
}

void WriteTimestampsFile(const fs::path& path, const std::vector<int64_t>& timestamps,
                         int chunk_frames) {
  BIPM_CHECK(chunk_frames > 0, "timestamps: chunk_frames must be > 0");
  std::ostringstream out;
  for (size_t i = 0; i < timestamps.size(); ++i) {
    out << timestamps[i] << " " << 1 + i / chunk_frames << "\n";
  }
  WriteFileAtomic(path, out.str());
}

void WriteExtrinsicsFile(const fs::path& path, const std::array<double, 6>& v) {
  std::ostringstream out;
  for (size_t i = 0; i < v.size(); ++i) out << (i ? " " : "") << Format("%.9g", v[i]);
  out << "\n";
  WriteFileAtomic(path, out.str());
}

void WriteSdkModelFiles(const fs::path& models_dir, const std::string& name,
                        const CameraModel& camera) {
  SdkIntrinsics intrinsics;
  intrinsics.fx = camera.K()(0, 0);
  intrinsics.fy = camera.K()(1, 1);
  intrinsics.cx = camera.K()(0, 2);
  intrinsics.cy = camera.K()(1, 2);
  intrinsics.camera_from_image = camera.image_from_camera().inverse();
  WriteSdkIntrinsics(models_dir / (name + ".txt"), intrinsics);
  const int w = camera.width(), h = camera.height();
  std::vector<double> lut_x(static_cast<size_t>(w) * h), lut_y(lut_x.size());
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const auto raw = camera.UndistortedToRaw(Eigen::Vector2d(u, v));
      BIPM_CHECK(raw, "synth: lens model has no raw position for undistorted pixel (", u, ", ", v,
                 ")");
      lut_x[static_cast<size_t>(v) * w + u] = raw->x();
      lut_y[static_cast<size_t>(v) * w + u] = raw->y();
    }
  }
  WriteSdkLut(models_dir / (name + "_distortion_lut.bin"), lut_x, lut_y);
}

void WriteVoCsv(const fs::path& path, const SynthScene& scene) {
  const auto& o = scene.options();
  const auto& ts = scene.timestamps();
  std::ostringstream out;
  out << "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw\n";
  Pose previous = scene.FrameWorldFromVehicle(0);
  for (size_t k = 1; k < ts.size(); ++k) {
    const Pose current = scene.FrameWorldFromVehicle(k);
    std::array<double, 6> v = XyzRpyFromPose(previous.inverse() * current);
    const double distance = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int i = 0; i < 3; ++i) {
      v[i] = v[i] * (1.0 + o.vo.scale_drift) +
             o.vo.translation_noise * HashGaussian(o.seed, 200 + i, k);
      v[3 + i] += o.vo.rotation_noise * HashGaussian(o.seed, 210 + i, k);
    }
    v[5] += o.vo.yaw_drift * distance;
    // A VO glitch: a larger jump of random direction and axis on this step.
    if (o.vo.glitch_probability > 0 && HashUniform(o.seed, 220, k) < o.vo.glitch_probability) {
      Eigen::Vector3d t(HashGaussian(o.seed, 221, k), HashGaussian(o.seed, 222, k),
                        HashGaussian(o.seed, 223, k));
      Eigen::Vector3d axis(HashGaussian(o.seed, 224, k), HashGaussian(o.seed, 225, k),
                           HashGaussian(o.seed, 226, k));
      t = t.normalized() * o.vo.glitch_translation;
      axis.normalize();
      for (int i = 0; i < 3; ++i) {
        v[i] += t[i];
        v[3 + i] += o.vo.glitch_rotation * axis[i];
      }
    }
    out << ts[k] << "," << ts[k - 1];
    for (double value : v) out << "," << Format("%.9f", value);
    out << "\n";
    previous = current;
  }
  WriteFileAtomic(path, out.str());
}

void WriteInsCsv(const fs::path& path, const SynthScene& scene) {
  const auto& o = scene.options();
  const SynthGeoreference geo =
      MakeGeoreference(o.geo.origin_latitude, o.geo.origin_longitude, o.geo.origin_altitude);
  const Pose vehicle_from_ins = PoseFromXyzRpy(o.geo.ins_extrinsics);
  std::ostringstream out;
  out << "timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,"
         "velocity_north,velocity_east,velocity_down,roll,pitch,yaw\n";
  for (const int64_t t : SensorTimestamps(scene, o.geo.ins_rate_hz)) {
    const double time = scene.TimeOf(t);
    const Pose world_from_ins = scene.WorldFromVehicle(time) * vehicle_from_ins;
    const double h = 1e-3;
    const Eigen::Vector3d velocity =
        ((scene.WorldFromVehicle(time + h) * vehicle_from_ins).translation() -
         (scene.WorldFromVehicle(time - h) * vehicle_from_ins).translation()) /
        (2 * h);
    const Eigen::Vector3d p = world_from_ins.translation();
    double lat, lon, alt, gamma;
    geo.ToGeodetic(p, &lat, &lon, &alt, &gamma);
    // Velocities are true-north referenced; grid north is gamma clockwise of true north.
    const double g = gamma * M_PI / 180.0;
    const double v_north = velocity.x() * std::cos(g) - velocity.y() * std::sin(g);
    const double v_east = velocity.x() * std::sin(g) + velocity.y() * std::cos(g);
    const auto rpy = XyzRpyFromPose(world_from_ins);
    out << t << ",INS_SOLUTION_GOOD," << Format("%.10f", lat) << "," << Format("%.10f", lon) << ","
        << Format("%.6f", alt) << "," << Format("%.6f", geo.origin_northing + p.x()) << ","
        << Format("%.6f", geo.origin_easting + p.y()) << "," << Format("%.6f", -alt) << ","
        << geo.ZoneString() << "," << Format("%.6f", v_north) << "," << Format("%.6f", v_east)
        << "," << Format("%.6f", velocity.z()) << "," << Format("%.9f", rpy[3]) << ","
        << Format("%.9f", rpy[4]) << "," << Format("%.9f", rpy[5]) << "\n";
  }
  WriteFileAtomic(path, out.str());
}

void WriteGpsCsv(const fs::path& path, const SynthScene& scene) {
  const auto& o = scene.options();
  const SynthGeoreference geo =
      MakeGeoreference(o.geo.origin_latitude, o.geo.origin_longitude, o.geo.origin_altitude);
  const Pose vehicle_from_ins = PoseFromXyzRpy(o.geo.ins_extrinsics);
  const double sigma = std::max(o.geo.gps_noise, 0.01);
  std::ostringstream out;
  out << "timestamp,num_satellites,latitude,longitude,altitude,latitude_sigma,longitude_sigma,"
         "altitude_sigma,northing,easting,down,utm_zone\n";
  int64_t k = 0;
  for (const int64_t t : SensorTimestamps(scene, o.geo.gps_rate_hz)) {
    Eigen::Vector3d p = (scene.WorldFromVehicle(scene.TimeOf(t)) * vehicle_from_ins).translation();
    for (int i = 0; i < 3; ++i) p[i] += o.geo.gps_noise * HashGaussian(o.seed, 300 + i, k);
    ++k;
    double lat, lon, alt;
    geo.ToGeodetic(p, &lat, &lon, &alt);
    out << t << "," << 9 + (k % 3) << "," << Format("%.10f", lat) << "," << Format("%.10f", lon)
        << "," << Format("%.6f", alt) << "," << Format("%.4f", sigma) << ","
        << Format("%.4f", sigma) << "," << Format("%.4f", 1.5 * sigma) << ","
        << Format("%.6f", geo.origin_northing + p.x()) << ","
        << Format("%.6f", geo.origin_easting + p.y()) << "," << Format("%.6f", -alt) << ","
        << geo.ZoneString() << "\n";
  }
  WriteFileAtomic(path, out.str());
}

}  // namespace bipm
