#include "robotcar/extrinsics.h"

#include <sstream>
#include <vector>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/text_lines.h"

namespace bipm {

std::array<double, 6> ReadExtrinsicsXyzRpy(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw InputError(file, "extrinsics file missing");
  TextLineReader reader(path);
  std::vector<double> values;
  std::string line;
  bool too_long = false;
  while (reader.Next(&line, &too_long)) {
    if (too_long) throw InputError(file, reader.line_number(), "line too long");
    std::istringstream in(line);
    std::string field;
    while (in >> field) {
      double value = 0;
      if (!ParseDouble(field, &value)) {
        throw InputError(file, reader.line_number(),
                         "not a finite number: '" + field + "' (expected x y z roll pitch yaw)");
      }
      if (values.size() == 6) {
        throw InputError(file, reader.line_number(),
                         "more than six numbers (expected x y z roll pitch yaw)");
      }
      values.push_back(value);
    }
  }
  if (values.size() != 6) {
    throw InputError(file,
                     Concat("expected six numbers (x y z roll pitch yaw), got ", values.size()));
  }
  return {values[0], values[1], values[2], values[3], values[4], values[5]};
}

bool ExtrinsicsAreCameraFromVehicle(const std::string& sensor) {
  return sensor == "stereo" || sensor == "mono_left" || sensor == "mono_right" ||
         sensor == "mono_rear";
}

Pose ReadExtrinsics(const std::filesystem::path& path) {
  const Pose transform = PoseFromXyzRpy(ReadExtrinsicsXyzRpy(path));
  if (ExtrinsicsAreCameraFromVehicle(path.stem().string())) return transform.inverse();
  return transform;
}

std::string ExtrinsicsFileForCamera(const std::string& camera_dir) {
  std::string dir = camera_dir;
  while (!dir.empty() && dir.back() == '/') dir.pop_back();
  if (dir == "stereo/centre" || dir == "stereo/left" || dir == "stereo/right") return "stereo.txt";
  if (dir == "mono_left" || dir == "mono_right" || dir == "mono_rear") return dir + ".txt";
  throw Error("no extrinsics file for camera directory '" + camera_dir + "'");
}

}  // namespace bipm
