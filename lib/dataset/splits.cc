#include "dataset/splits.h"

#include <GeographicLib/UTMUPS.hpp>
#include <cmath>
#include <set>

#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"

namespace bipm {

std::vector<SplitFraction> ParseSplits(const std::string& text) {
  std::vector<SplitFraction> splits;
  std::set<std::string> names;
  double sum = 0.0;
  for (const std::string& raw : SplitString(text, ',')) {
    const std::string part = Trim(raw);
    const size_t eq = part.find('=');
    BIPM_CHECK(eq != std::string::npos, "--splits: expected name=fraction, got '", part, "'");
    SplitFraction split{Trim(part.substr(0, eq)), 0.0};
    BIPM_CHECK(!split.name.empty(), "--splits: empty split name in '", text, "'");
    for (char c : split.name) {
      BIPM_CHECK((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_',
                 "--splits: split names must be [a-z0-9_]+, got '", split.name, "'");
    }
    BIPM_CHECK(names.insert(split.name).second, "--splits: duplicate split '", split.name, "'");
    BIPM_CHECK(ParseDouble(Trim(part.substr(eq + 1)), &split.fraction) && split.fraction > 0.0 &&
                   split.fraction <= 1.0,
               "--splits: fraction of '", split.name, "' must be in (0, 1]");
    sum += split.fraction;
    splits.push_back(split);
  }
  BIPM_CHECK(!splits.empty(), "--splits: no split given");
  BIPM_CHECK(std::abs(sum - 1.0) < 1e-6, "--splits: fractions sum to ", sum, ", not 1");
  return splits;
}

std::string FormatSplits(const std::vector<SplitFraction>& splits) {
  std::string text;
  for (const auto& split : splits) {
    if (!text.empty()) text += ",";
    text += Concat(split.name, "=", split.fraction);
  }
  return text;
}

std::string TileKey::ToString() const { return Concat(frame, ":", x, ":", y); }

TileKey UtmTile(double latitude, double longitude, double tile_size) {
  BIPM_CHECK(std::isfinite(latitude) && std::isfinite(longitude) && std::abs(latitude) <= 90.0,
             "UtmTile: invalid position ", latitude, ", ", longitude);
  BIPM_CHECK(tile_size > 0.0, "UtmTile: tile size must be > 0");
  int zone = 0;
  bool north = true;
  double easting = 0.0, northing = 0.0;
  GeographicLib::UTMUPS::Forward(latitude, longitude, zone, north, easting, northing);
  TileKey key;
  key.frame = Concat("utm", zone, north ? "N" : "S");
  key.x = static_cast<int64_t>(std::floor(easting / tile_size));
  key.y = static_cast<int64_t>(std::floor(northing / tile_size));
  return key;
}

TileKey LocalTile(const std::string& traversal, double x, double y, double tile_size) {
  BIPM_CHECK(std::isfinite(x) && std::isfinite(y) && tile_size > 0.0,
             "LocalTile: invalid position or tile size");
  TileKey key;
  key.frame = "vo:" + traversal;
  key.x = static_cast<int64_t>(std::floor(x / tile_size));
  key.y = static_cast<int64_t>(std::floor(y / tile_size));
  return key;
}

const std::string& SplitForTile(const TileKey& tile, const std::vector<SplitFraction>& splits,
                                uint64_t seed) {
  BIPM_CHECK(!splits.empty(), "SplitForTile: no splits");
  const std::string text = Concat(tile.ToString(), "#", seed);
  // The top 53 bits of the hash as a uniform number in [0, 1).
  const uint64_t hash = Fnv1a64(text.data(), text.size());
  uint64_t mixed = hash ^ (hash >> 29);
  mixed *= 0xbf58476d1ce4e5b9ULL;
  mixed ^= mixed >> 32;
  const double u = static_cast<double>(mixed >> 11) / 9007199254740992.0;
  double cumulative = 0.0;
  for (const auto& split : splits) {
    cumulative += split.fraction;
    if (u < cumulative) return split.name;
  }
  return splits.back().name;
}

}  // namespace bipm
