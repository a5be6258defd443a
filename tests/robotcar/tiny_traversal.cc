#include "robotcar/tiny_traversal.h"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"
#include "robotcar/geo.h"
#include "testing/test_util.h"

namespace bipm::testing {

const char kInsHeader[] =
    "timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,"
    "velocity_north,velocity_east,velocity_down,roll,pitch,yaw\n";
const char kGpsHeader[] =
    "timestamp,num_satellites,latitude,longitude,altitude,latitude_sigma,longitude_sigma,"
    "altitude_sigma,northing,easting,down,utm_zone\n";

bool HasProblem(const std::vector<Problem>& problems, const std::filesystem::path& file,
                int64_t line, const std::string& needle) {
  for (const auto& p : problems) {
    if (p.file == file.string() && (line == 0 || p.line == line) &&
        p.message.find(needle) != std::string::npos) {
      return true;
    }
  }
  return false;
}

std::string DumpProblems(const std::vector<Problem>& problems) {
  std::string out;
  for (const auto& p : problems) out += p.ToString() + "\n";
  return out;
}

std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::vector<int64_t> TinyFrameTimes(const TinyTraversalSpec& spec) {
  std::vector<int64_t> times;
  for (int i = 0; i < spec.frames; ++i) times.push_back(spec.start + i * spec.period);
  return times;
}

std::string InsRowText(int64_t timestamp, double latitude, double longitude, double altitude,
                       double roll, double pitch, double yaw, const std::string& zone) {
  const auto parsed = ParseUtmZone(zone);
  const auto utm = GeodeticToUtm(latitude, longitude, *parsed);
  std::ostringstream out;
  out << std::setprecision(12) << timestamp << ",INS_SOLUTION_GOOD," << latitude << "," << longitude
      << "," << altitude << "," << utm->northing << "," << utm->easting << "," << -altitude << ","
      << zone << ",0,0,0," << roll << "," << pitch << "," << yaw << "\n";
  return out.str();
}

std::string GpsRowText(int64_t timestamp, double latitude, double longitude, double altitude,
                       const std::string& zone) {
  const auto parsed = ParseUtmZone(zone);
  const auto utm = GeodeticToUtm(latitude, longitude, *parsed);
  std::ostringstream out;
  out << std::setprecision(12) << timestamp << ",9," << latitude << "," << longitude << ","
      << altitude << ",0.5,0.5,1.0," << utm->northing << "," << utm->easting << "," << -altitude
      << "," << zone << "\n";
  return out.str();
}

void WriteTinyTraversal(const std::filesystem::path& root, const TinyTraversalSpec& spec) {
  std::filesystem::create_directories(root / "stereo" / "centre");
  const auto times = TinyFrameTimes(spec);
  std::ostringstream stamps;
  for (size_t i = 0; i < times.size(); ++i) {
    stamps << times[i] << " " << 1 + i / 8 << "\n";
    const cv::Vec3b colour(static_cast<uint8_t>(20 + i), 120, 200);
    cv::imwrite((root / "stereo" / "centre" / (std::to_string(times[i]) + ".png")).string(),
                MakeMosaic(spec.width, spec.height, "GBRG", colour));
  }
  WriteText(root / "stereo.timestamps", stamps.str());
  const double step = spec.speed * spec.period * 1e-6;
  if (spec.vo) {
    std::ostringstream vo;
    vo << "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw\n";
    for (size_t i = 1; i < times.size(); ++i) {
      vo << times[i] << "," << times[i - 1] << "," << step << ",0,0,0,0,0.01\n";
    }
    WriteText(root / "vo" / "vo.csv", vo.str());
  }
  // INS and GPS cover a little more than the frames, heading north.
  const double lat0 = 51.7606, lon0 = -1.2610;
  const double metres_per_degree = 111257.0;
  const int64_t begin = spec.start - 100000, end = times.back() + 100000;
  if (spec.ins) {
    std::string ins = kInsHeader;
    for (int64_t t = begin; t <= end; t += 20000) {
      const double north = spec.speed * (t - spec.start) * 1e-6;
      ins += InsRowText(t, lat0 + north / metres_per_degree, lon0, 100.0, 0.0, 0.0, 0.0);
    }
    WriteText(root / "gps" / "ins.csv", ins);
  }
  if (spec.gps) {
    std::string gps = kGpsHeader;
    for (int64_t t = begin; t <= end + 200000; t += 200000) {
      const double north = spec.speed * (t - spec.start) * 1e-6;
      gps += GpsRowText(t, lat0 + north / metres_per_degree, lon0, 100.0);
    }
    WriteText(root / "gps" / "gps.csv", gps);
  }
}

}  // namespace bipm::testing
