// Deterministic geographic train/test splits.
//
// The route is cut into square tiles of a global metric frame (UTM, via
// GeographicLib), and each tile belongs to exactly one split, chosen by a hash
// of its coordinates and a seed. The same place therefore lands in the same
// split in every traversal of the route, and never in two splits.
// Traversals without INS fall back to tiles of their own VO frame (their
// first pose); such tiles are private to the traversal.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace bipm {

struct SplitFraction {
  std::string name;  // [a-z0-9_]+, e.g. "train"
  double fraction;   // > 0; all fractions sum to 1
};

// Parses "train=0.8,test=0.2". Throws Error on bad names, duplicates,
// non-positive fractions or a sum that is not 1 (within 1e-6).
std::vector<SplitFraction> ParseSplits(const std::string& text);
std::string FormatSplits(const std::vector<SplitFraction>& splits);

struct TileKey {
  std::string frame;  // "utm30N" or "vo:<traversal>"
  int64_t x = 0, y = 0;
  std::string ToString() const;  // "utm30N:1234:-56"
};

// The UTM tile of a WGS84 position; tile_size in metres.
TileKey UtmTile(double latitude, double longitude, double tile_size);
// The tile of a position in a traversal's own metric frame.
TileKey LocalTile(const std::string& traversal, double x, double y, double tile_size);

// The split a tile belongs to: a hash of (tile, seed) mapped to [0, 1) and
// looked up in the cumulative fractions. Same inputs, same split, always.
const std::string& SplitForTile(const TileKey& tile, const std::vector<SplitFraction>& splits,
                                uint64_t seed);

}  // namespace bipm
