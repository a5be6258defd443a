// DATASET/.items/<id>.json records, read back when `bipm pairs` resumes.
// Any text either parses or throws bipm::Error; a record that parses must
// format into text that parses again and formats to the same bytes (an
// exception there escapes and is reported as a crash).
#include "core/error.h"
#include "dataset/pairs_manifest.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text = bipm::fuzz::AsString(data, size);
  bipm::PairRecord record;
  try {
    record = bipm::ParseRecordJson(text, "fuzz.json");
  } catch (const bipm::Error&) {
    return 0;
  }
  const std::string formatted = bipm::FormatRecordJson(record);
  const bipm::PairRecord again = bipm::ParseRecordJson(formatted, "again.json");
  if (bipm::FormatRecordJson(again) != formatted) __builtin_trap();
  return 0;
}
