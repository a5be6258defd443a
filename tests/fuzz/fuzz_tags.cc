// tags/<traversal>.yaml and traversal lists (lib/dataset/manifest_select.h).
// The first byte picks the reader.
#include "core/error.h"
#include "dataset/manifest_select.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  try {
    if (data[0] & 1) {
      const auto path = bipm::fuzz::WriteInput(data + 1, size - 1, "traversal.yaml");
      for (const auto& tag : bipm::ReadTagsFile(path)) {
        if (tag.empty()) __builtin_trap();
      }
    } else {
      const auto path = bipm::fuzz::WriteInput(data + 1, size - 1, "selection.csv");
      const auto list = bipm::ReadTraversalList(path);
      for (const auto& name : list.names) {
        if (name.empty() || name == "." || name == ".." || name.find('/') != std::string::npos) {
          __builtin_trap();
        }
      }
    }
  } catch (const bipm::Error&) {
  }
  return 0;
}
