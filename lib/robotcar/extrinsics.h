// extrinsics/<sensor>.txt: six numbers "x y z roll pitch yaw" (metres,
// radians), built into SE(3) as in the SDK (rotation Rz*Ry*Rx).
//
// The SDK does not use one direction for every file. For the cameras
// (stereo.txt, mono_left.txt, mono_right.txt, mono_rear.txt) it uses the
// transform as G_camera_vehicle, i.e. camera_from_vehicle
// (project_laser_into_camera.py); for every other sensor (ins, lms_*, ldmrs,
// radar, velodyne_*) as vehicle_from_sensor (build_pointcloud.py). The real
// files agree: read as camera_from_vehicle, mono_left sits 0.6 m left of the
// stereo camera looking left; read the other way it would sit 1.6 m to the
// right, outside the car, looking right.
#pragma once

#include <array>
#include <filesystem>
#include <string>

#include "geometry/pose.h"

namespace bipm {

// The six numbers of an extrinsics file. Throws InputError naming file and
// line for a missing file, a non-finite or non-numeric field, or a count
// other than six.
std::array<double, 6> ReadExtrinsicsXyzRpy(const std::filesystem::path& path);

// True for the sensors whose file the SDK uses as camera_from_vehicle
// (by file stem: stereo, mono_left, mono_right, mono_rear).
bool ExtrinsicsAreCameraFromVehicle(const std::string& sensor);

// vehicle_from_sensor for the sensor named by the file's stem, applying the
// SDK's per-sensor direction (above).
Pose ReadExtrinsics(const std::filesystem::path& path);

// The extrinsics file of a camera directory: stereo/* -> stereo.txt,
// mono_* -> mono_*.txt. Throws Error for an unknown directory.
std::string ExtrinsicsFileForCamera(const std::string& camera_dir);

}  // namespace bipm
