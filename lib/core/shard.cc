#include "core/shard.h"

#include <algorithm>
#include <regex>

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

std::string ShardRecord::ToYaml() const {
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "format" << YAML::Value << kShardRecordFormat;
  out << YAML::Key << "stage" << YAML::Value << stage;
  out << YAML::Key << "shard" << YAML::Value << YAML::Flow << YAML::BeginSeq << shard.index
      << shard.count << YAML::EndSeq;
  out << YAML::Key << "range" << YAML::Value << YAML::Flow << YAML::BeginSeq << begin << end
      << YAML::EndSeq;
  out << YAML::Key << "items" << YAML::Value << items;
  out << YAML::Key << "digest" << YAML::Value << YAML::DoubleQuoted << digest;
  out << YAML::Key << "files" << YAML::Value << YAML::BeginSeq;
  for (const std::string& file : files) out << YAML::DoubleQuoted << file;
  out << YAML::EndSeq;
  out << YAML::Key << "payload" << YAML::Value << payload;
  out << YAML::Key << "complete" << YAML::Value << true;
  out << YAML::EndMap;
  BIPM_CHECK(out.good(), "shard record of ", stage, " ", shard.ToString(), ": ",
             out.GetLastError());
  return std::string(out.c_str()) + "\n";
}

namespace {

// The value of `key` in the record's map, converted; throws InputError
// naming the key.
template <typename T>
T Field(const YAML::Node& node, const char* key, const std::string& source) {
  const YAML::Node value = node[key];
  if (!value) throw InputError(source, Concat("shard record without '", key, "'"));
  try {
    return value.as<T>();
  } catch (const YAML::Exception&) {
    throw InputError(source, value.Mark().line + 1, Concat("bad '", key, "' in shard record"));
  }
}

// The first line of a record of an older version: "bipm-<stage>-shard 1".
const std::regex& OldFormat() {
  static const std::regex format(R"(bipm-([a-z]+)-shard 1)");
  return format;
}

}  // namespace

ShardRecord ShardRecord::Parse(const std::string& text, const std::string& source) {
  std::smatch m;
  const std::string first = text.substr(0, text.find('\n'));
  if (std::regex_match(first, m, OldFormat())) {
    throw InputError(
        source, 1,
        Concat("shard record of an older bipm version ('", first, "'): re-run this shard"));
  }
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(source, e.mark.line + 1, Concat("not a shard record (YAML: ", e.msg, ")"));
  }
  if (!root.IsMap()) throw InputError(source, "not a shard record (not a YAML map)");
  const std::string format = Field<std::string>(root, "format", source);
  if (format != kShardRecordFormat) {
    throw InputError(source, Concat("shard record format '", format, "', this bipm reads '",
                                    kShardRecordFormat, "': re-run this shard"));
  }
  if (!root["complete"] || !Field<bool>(root, "complete", source)) {
    throw InputError(source, "shard record is cut short (no 'complete: true')");
  }
  ShardRecord r;
  r.stage = Field<std::string>(root, "stage", source);
  const auto shard = Field<std::vector<int64_t>>(root, "shard", source);
  const auto range = Field<std::vector<int64_t>>(root, "range", source);
  if (shard.size() != 2) throw InputError(source, "'shard' is not [K, N]");
  if (range.size() != 2) throw InputError(source, "'range' is not [begin, end]");
  r.items = Field<int64_t>(root, "items", source);
  r.digest = Field<std::string>(root, "digest", source);
  r.files = Field<std::vector<std::string>>(root, "files", source);
  r.payload = root["payload"];
  if (shard[1] < 1 || shard[1] > ShardSpec::kMaxShards || shard[0] < 0 || shard[0] >= shard[1]) {
    throw InputError(source, Concat("shard ", shard[0], "/", shard[1], " is not a shard K/N"));
  }
  r.shard = ShardSpec{static_cast<int>(shard[0]), static_cast<int>(shard[1])};
  r.begin = range[0];
  r.end = range[1];
  if (r.begin < 0 || r.begin > r.end || r.end > r.items) {
    throw InputError(
        source, Concat("range [", r.begin, ", ", r.end, ") is not a block of ", r.items, " items"));
  }
  return r;
}

void WriteShardRecord(const fs::path& out, const ShardRecord& record) {
  CreateDirectories(out / kShardsDir);
  WriteFileAtomic(out / ShardRecordName(record.shard), record.ToYaml());
}

void ShardMergeResult::Fail(int k, int n, const std::string& problem) {
  problems.push_back(Concat("shard ", k, "/", n, ": ", problem));
  const auto at = std::lower_bound(resubmit.begin(), resubmit.end(), k);
  if (at == resubmit.end() || *at != k) resubmit.insert(at, k);
}

std::string ShardRecordsStage(const std::map<int, fs::path>& paths) {
  std::string older;
  for (const auto& [k, path] : paths) {
    std::string text;
    try {
      text = ReadFileToString(path);
      return ShardRecord::Parse(text, path.string()).stage;
    } catch (const Error&) {
      std::smatch m;
      const std::string first = text.substr(0, text.find('\n'));
      if (older.empty() && std::regex_match(first, m, OldFormat())) older = m[1].str();
    }
  }
  return older;
}

ShardMergeResult CheckShardBlock(const fs::path& out, int n, const std::map<int, fs::path>& paths,
                                 const std::string& stage,
                                 std::vector<std::optional<ShardRecord>>* records) {
  ShardMergeResult result;
  records->assign(n, std::nullopt);
  // The digest most shards agree on is the work list's; a shard with another
  // one ran with other inputs or options (or before they changed).
  std::map<std::string, int> votes;
  for (int k = 0; k < n; ++k) {
    const auto it = paths.find(k);
    if (it == paths.end()) {
      result.Fail(k, n, "no shard record (not run, still running, or failed)");
      continue;
    }
    try {
      ShardRecord r = ShardRecord::Parse(ReadFileToString(it->second), it->second.string());
      if (r.stage != stage) {
        throw InputError(it->second.string(), Concat("a shard record of ", r.stage, ", not of ",
                                                     stage.empty() ? "a known stage" : stage));
      }
      if (r.shard.index != k || r.shard.count != n) {
        throw InputError(it->second.string(),
                         Concat("record names another shard (", r.shard.ToString(), ")"));
      }
      ++votes[r.digest];
      (*records)[k] = std::move(r);
    } catch (const Error& e) {
      result.Fail(k, n, e.what());
    }
  }
  std::string digest;
  int most = 0;
  for (const auto& [d, count] : votes) {
    if (count > most) {
      digest = d;
      most = count;
    }
  }
  std::optional<int64_t> items;
  for (int k = 0; k < n; ++k) {
    std::optional<ShardRecord>& r = (*records)[k];
    if (!r) continue;
    if (r->digest != digest) {
      result.Fail(k, n,
                  Concat("made from other inputs or options (work list ", r->digest,
                         ", the others' ", digest, ")"));
      r.reset();
      continue;
    }
    if (!items) items = r->items;
    const auto [begin, end] = ShardSpec{k, n}.Range(static_cast<size_t>(*items));
    if (r->items != *items || r->begin != static_cast<int64_t>(begin) ||
        r->end != static_cast<int64_t>(end)) {
      result.Fail(k, n,
                  Concat("range [", r->begin, ", ", r->end, ") of ", r->items,
                         " items is not the block [", begin, ", ", end, ") of ", *items, " items"));
      r.reset();
      continue;
    }
    int64_t missing = 0;
    std::string first;
    for (const std::string& file : r->files) {
      std::error_code ec;
      if (!fs::is_regular_file(out / file, ec) && missing++ == 0) first = file;
    }
    if (missing > 0) {
      result.Fail(k, n, Concat(missing, " files missing (first: ", first, ")"));
      r.reset();
    }
  }
  result.items = items.value_or(0);
  return result;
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
