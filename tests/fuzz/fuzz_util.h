// Shared by the libFuzzer targets: most readers take a path, so the input is
// written to a per-process file in /dev/shm (RAM) before the reader runs.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace bipm::fuzz {

// Writes data to <dir>/<name> (dir = /dev/shm/bipm_fuzz_<pid>, or the system
// temp dir when /dev/shm is missing) and returns the path. The file name
// matters for readers that look at the stem (extrinsics).
inline std::filesystem::path WriteInput(const uint8_t* data, size_t size, const std::string& name) {
  static const std::filesystem::path dir = [] {
    std::filesystem::path base =
        std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    std::filesystem::path d = base / ("bipm_fuzz_" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  std::filesystem::path path = dir / name;
  FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) __builtin_trap();
  if (size > 0 && std::fwrite(data, 1, size, file) != size) __builtin_trap();
  std::fclose(file);
  return path;
}

inline std::string AsString(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

}  // namespace bipm::fuzz
