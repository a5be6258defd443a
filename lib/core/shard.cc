#include "core/shard.h"

#include "core/error.h"
#include "core/files.h"

namespace bipm {

std::string ShardSpec::ToString() const {
  return enabled() ? Concat(index, "/", count) : std::string();
}

void ShardSpec::Validate(const std::string& command) const {
  if (!enabled()) return;
  BIPM_CHECK(count >= 1 && count <= kMaxShards, command,
             ": --shard K/N needs 1 <= N <= ", kMaxShards, ", got N = ", count);
  BIPM_CHECK(index >= 0 && index < count, command,
             ": --shard K/N needs 0 <= K < N (K is 0-based, like SLURM_ARRAY_TASK_ID), got ", index,
             "/", count);
}

std::pair<size_t, size_t> ShardSpec::Range(size_t items) const {
  if (!enabled()) return {0, items};
  // items * count stays far below 2^64 for any real work list.
  const auto cut = [&](int k) {
    return static_cast<size_t>(static_cast<unsigned long long>(items) * k / count);
  };
  return {cut(index), cut(index + 1)};
}

int ShardSpec::OwnerOf(size_t position, size_t items) const {
  if (!enabled()) return 0;
  // The largest k with items*k/N <= position.
  int k = static_cast<int>(static_cast<unsigned long long>(position) * count / items);
  while (k + 1 < count && static_cast<unsigned long long>(items) * (k + 1) / count <= position) ++k;
  while (k > 0 && static_cast<unsigned long long>(items) * k / count > position) --k;
  return k;
}

std::string ShardRecordName(const ShardSpec& shard) {
  return Concat(kShardsDir, "/", shard.index, "-of-", shard.count, ".txt");
}

ShardSpec ParseShard(const std::string& text) {
  const std::vector<std::string> parts = SplitString(text, '/');
  int64_t k = -1, n = -1;
  const bool digits = parts.size() == 2 && !parts[0].empty() && !parts[1].empty() &&
                      parts[0].find_first_not_of("0123456789") == std::string::npos &&
                      parts[1].find_first_not_of("0123456789") == std::string::npos &&
                      parts[0].size() <= 9 && parts[1].size() <= 9;
  if (!digits || !ParseInt64(parts[0], &k) || !ParseInt64(parts[1], &n)) {
    throw Error(Concat("--shard: expected K/N (e.g. 0/8, K 0-based), got '", text, "'"));
  }
  ShardSpec spec;
  spec.index = static_cast<int>(k);
  spec.count = static_cast<int>(n);
  if (spec.count < 1) throw Error(Concat("--shard: N must be >= 1, got '", text, "'"));
  spec.Validate("--shard");
  return spec;
}

}  // namespace bipm
