// Counter-based random numbers: a pure function of (seed, stream, index), so
// results never depend on thread scheduling or evaluation order.
#pragma once

#include <cmath>
#include <cstdint>

namespace bipm {

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

inline uint64_t Hash3(uint64_t seed, uint64_t stream, uint64_t index) {
  return SplitMix64(SplitMix64(SplitMix64(seed) ^ stream) ^ index);
}

// Uniform in [0, 1).
inline double HashUniform(uint64_t seed, uint64_t stream, uint64_t index) {
  return static_cast<double>(Hash3(seed, stream, index) >> 11) * (1.0 / 9007199254740992.0);
}

// Uniform in [-1, 1).
inline float HashSigned(uint64_t seed, uint64_t stream, uint64_t index) {
  return static_cast<float>(2.0 * HashUniform(seed, stream, index) - 1.0);
}

// Standard normal (Box-Muller on two hashed uniforms).
inline double HashGaussian(uint64_t seed, uint64_t stream, uint64_t index) {
  const uint64_t h = Hash3(seed, stream, index);
  const double u1 = (static_cast<double>(h >> 40) + 0.5) * (1.0 / 16777216.0);
  const double u2 = static_cast<double>(h & 0xffffff) * (1.0 / 16777216.0);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

// Approximately standard normal from one hash: the sum of four 16-bit uniforms
// (Irwin-Hall, bounded at +-3.46), for per-pixel sensor noise where a
// Box-Muller per pixel costs more than the rest of the pixel. `key` is
// Hash3(seed, stream, 0) or any other well-mixed per-stream constant.
inline float HashNoise(uint64_t key, uint64_t index) {
  const uint64_t h = SplitMix64(key ^ index);
  const uint32_t sum = static_cast<uint32_t>(h & 0xffff) +
                       static_cast<uint32_t>((h >> 16) & 0xffff) +
                       static_cast<uint32_t>((h >> 32) & 0xffff) + static_cast<uint32_t>(h >> 48);
  // Mean 2 * 65535, variance 4 * (65536^2 - 1) / 12.
  constexpr float kScale = 1.7320508f / 65536.0f;
  return (static_cast<float>(sum) - 131070.0f) * kScale;
}

}  // namespace bipm
