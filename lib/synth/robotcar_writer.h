// Writers for the RobotCar on-disk formats that a synthetic traversal needs
// (formats as in the SDK README: timestamps, vo.csv, ins.csv, gps.csv,
// extrinsics, models). All go through WriteFileAtomic.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "camera/camera_model.h"
#include "geometry/pose.h"

namespace bipm {

namespace fs = std::filesystem;

class SynthScene;

// `<timestamp> <chunk>` per line; chunks are 1-based, chunk_frames per chunk.
void WriteTimestampsFile(const fs::path& path, const std::vector<int64_t>& timestamps,
                         int chunk_frames);
// `x y z roll pitch yaw` of sensor-in-vehicle.
void WriteExtrinsicsFile(const fs::path& path, const std::array<double, 6>& xyzrpy);
// models/<name>.txt (fx fy cx cy of the undistorted image, G_camera_image) and
// models/<name>_distortion_lut.bin (raw position of every undistorted pixel).
void WriteSdkModelFiles(const fs::path& models_dir, const std::string& name,
                        const CameraModel& camera);

// vo/vo.csv: row k (k >= 1) is source t_k, destination t_{k-1},
// xyzrpy of vehicle_{k-1}_from_vehicle_k, with the options' noise and drift.
void WriteVoCsv(const fs::path& path, const SynthScene& scene);
// gps/ins.csv and gps/gps.csv around the frames (half a second before and after).
void WriteInsCsv(const fs::path& path, const SynthScene& scene);
void WriteGpsCsv(const fs::path& path, const SynthScene& scene);

// UTM georeference of the world frame (x = northing - origin_northing,
// y = easting - origin_easting, z = origin_altitude - altitude).
struct SynthGeoreference {
  int zone = 30;
  bool northern = true;
  char band = 'U';
  double origin_northing = 0, origin_easting = 0, origin_altitude = 0;
  double origin_latitude = 0, origin_longitude = 0;
  std::string ZoneString() const;  // e.g. "30U"
  // World (x, y, z) -> latitude, longitude (degrees), altitude (m); gamma =
  // meridian convergence (degrees, bearing of grid north from true north).
  void ToGeodetic(const Eigen::Vector3d& p_in_world, double* latitude, double* longitude,
                  double* altitude, double* gamma = nullptr) const;
};
SynthGeoreference MakeGeoreference(double latitude, double longitude, double altitude);

}  // namespace bipm
