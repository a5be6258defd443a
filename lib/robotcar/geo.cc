#include "robotcar/geo.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <GeographicLib/UTMUPS.hpp>
#include <cctype>

#include "core/error.h"
#include "core/files.h"

namespace bipm {

bool ValidLatLon(double latitude, double longitude) {
  return latitude >= -90.0 && latitude <= 90.0 && longitude >= -180.0 && longitude <= 180.0;
}

LocalFrame::LocalFrame(double latitude0, double longitude0, double altitude0)
    : latitude0_(latitude0), longitude0_(longitude0), altitude0_(altitude0) {
  BIPM_CHECK(ValidLatLon(latitude0, longitude0) && std::isfinite(altitude0),
             "local frame: invalid origin ", latitude0, ", ", longitude0, ", ", altitude0);
  frame_ = std::make_unique<GeographicLib::LocalCartesian>(latitude0, longitude0, altitude0);
}

LocalFrame::~LocalFrame() = default;

LocalFrame::LocalFrame(const LocalFrame& other)
    : latitude0_(other.latitude0_),
      longitude0_(other.longitude0_),
      altitude0_(other.altitude0_),
      frame_(std::make_unique<GeographicLib::LocalCartesian>(*other.frame_)) {}

LocalFrame& LocalFrame::operator=(const LocalFrame& other) {
  if (this != &other) {
    latitude0_ = other.latitude0_;
    longitude0_ = other.longitude0_;
    altitude0_ = other.altitude0_;
    frame_ = std::make_unique<GeographicLib::LocalCartesian>(*other.frame_);
  }
  return *this;
}

Eigen::Vector3d LocalFrame::Enu(double latitude, double longitude, double altitude) const {
  double east = 0, north = 0, up = 0;
  frame_->Forward(latitude, longitude, altitude, east, north, up);
  return {east, north, up};
}

Eigen::Vector3d LocalFrame::Ned(double latitude, double longitude, double altitude) const {
  const Eigen::Vector3d enu = Enu(latitude, longitude, altitude);
  return {enu.y(), enu.x(), -enu.z()};
}

std::string UtmZone::ToString() const { return Concat(zone, northern ? " north" : " south"); }

std::optional<UtmZone> ParseUtmZone(const std::string& text) {
  const std::string trimmed = Trim(text);
  size_t digits = 0;
  while (digits < trimmed.size() && std::isdigit(static_cast<unsigned char>(trimmed[digits]))) {
    ++digits;
  }
  if (digits == 0 || digits > 2) return std::nullopt;
  UtmZone zone;
  zone.zone = std::stoi(trimmed.substr(0, digits));
  if (zone.zone < 1 || zone.zone > 60) return std::nullopt;
  const std::string band = Trim(trimmed.substr(digits));
  if (band.empty()) return zone;
  if (band.size() != 1) return std::nullopt;
  const char letter = static_cast<char>(std::toupper(static_cast<unsigned char>(band[0])));
  if (letter < 'C' || letter > 'X' || letter == 'I' || letter == 'O') return std::nullopt;
  zone.northern = letter >= 'N';
  return zone;
}

std::optional<UtmPoint> GeodeticToUtm(double latitude, double longitude, const UtmZone& zone) {
  if (!ValidLatLon(latitude, longitude) || latitude < -80.0 || latitude > 84.0) {
    return std::nullopt;
  }
  try {
    int out_zone = 0;
    bool northp = false;
    double x = 0, y = 0, gamma = 0, k = 0;
    GeographicLib::UTMUPS::Forward(latitude, longitude, out_zone, northp, x, y, gamma, k,
                                   zone.zone);
    // Forward picks the hemisphere from the latitude; express the northing in
    // the requested hemisphere's false-northing convention.
    if (northp != zone.northern) y += zone.northern ? -10000000.0 : 10000000.0;
    return UtmPoint{y, x};
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

std::optional<UtmZone> ValidateGeodeticRow(double latitude, double longitude,
                                           const std::string& zone_field, int64_t timestamp,
                                           const int64_t* previous_timestamp,
                                           const std::string& file, int64_t line,
                                           std::vector<Problem>* problems) {
  if (!ValidLatLon(latitude, longitude)) {
    AddProblem(
        problems, file, line,
        Concat("latitude/longitude ", latitude, ", ", longitude, " out of range; row skipped"));
    return std::nullopt;
  }
  const auto zone = ParseUtmZone(zone_field);
  if (!zone) {
    AddProblem(problems, file, line,
               "utm_zone '" + Trim(zone_field) + "' is not a UTM zone like 30U; row skipped");
    return std::nullopt;
  }
  if (previous_timestamp != nullptr && timestamp <= *previous_timestamp) {
    AddProblem(problems, file, line,
               Concat("timestamp ", timestamp,
                      timestamp == *previous_timestamp ? " repeats the previous row"
                                                       : " is earlier than the previous row",
                      " (not monotonic); row skipped"));
    return std::nullopt;
  }
  return zone;
}

}  // namespace bipm
