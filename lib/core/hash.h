// Stable content hashes for option sets and manifests (FNV-1a 64, hex).
#pragma once

#include <cstdint>
#include <string>

namespace bipm {

uint64_t Fnv1a64(const void* data, size_t size, uint64_t seed = 0xcbf29ce484222325ULL);
std::string HashHex(const std::string& text);

}  // namespace bipm
