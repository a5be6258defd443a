#include "dataset/pairs_shards.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdio>
#include <regex>
#include <set>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/log.h"

namespace bipm {
namespace {

constexpr const char* kPairsFormat = "bipm-pairs-shard 1";

std::string Hex(uint64_t value) {
  char buffer[17];
  std::snprintf(buffer, sizeof(buffer), "%016llx", static_cast<unsigned long long>(value));
  return buffer;
}

std::string ShardList(const std::vector<int>& shards) {
  std::string out;
  for (size_t i = 0; i < shards.size();) {
    // Runs of consecutive shards as "a-b", as sbatch --array takes them.
    size_t j = i;
    while (j + 1 < shards.size() && shards[j + 1] == shards[j] + 1) ++j;
    out += (out.empty() ? "" : ",") + std::to_string(shards[i]);
    if (j > i) out += "-" + std::to_string(shards[j]);
    i = j + 1;
  }
  return out;
}

}  // namespace

void PairsWorkListDigest::AddId(const std::string& id) {
  hash_ = Fnv1a64(id.data(), id.size(), hash_);
  hash_ = Fnv1a64("\n", 1, hash_);
}

std::string PairsWorkListDigest::Finish(const std::string& dataset_yaml_template) const {
  return Hex(Fnv1a64(dataset_yaml_template.data(), dataset_yaml_template.size(), hash_));
}

std::string FormatShardRecord(const PairsShardRecord& r) {
  std::string out =
      Concat(kPairsFormat, "\nshard ", r.shard.index, " ", r.shard.count, "\nrange ", r.begin, " ",
             r.end, " ", r.total, "\ndigest ", r.digest, "\nitems ", r.items.size(), "\n");
  for (const auto& [id, hash] : r.items) out += Concat(id, " ", hash, "\n");
  const std::vector<std::string> lines = SplitString(r.dataset_yaml_template, '\n');
  // SplitString keeps the empty field after a final newline; the template
  // always ends with one, so that field is not a line.
  const size_t count = lines.empty() ? 0 : lines.size() - 1;
  out += Concat("dataset_yaml ", count, "\n");
  for (size_t i = 0; i < count; ++i) out += lines[i] + "\n";
  return out + "end\n";
}

PairsShardRecord ParseShardRecord(const std::string& text, const std::string& source) {
  std::vector<std::string> lines = SplitString(text, '\n');
  size_t at = 0;
  auto next = [&]() -> const std::string& {
    if (at >= lines.size()) throw InputError(source, static_cast<int>(at), "record is cut short");
    return lines[at++];
  };
  auto fields = [&](const std::string& key, size_t n) {
    const std::string& line = next();
    std::vector<std::string> f = SplitString(line, ' ');
    if (f.size() != n + 1 || f[0] != key) {
      throw InputError(source, static_cast<int>(at),
                       Concat("expected '", key, "' with ", n, " values, got '", line, "'"));
    }
    return f;
  };
  auto number = [&](const std::string& field) {
    int64_t value = 0;
    if (!ParseInt64(field, &value) || value < 0) {
      throw InputError(source, static_cast<int>(at), Concat("bad number '", field, "'"));
    }
    return value;
  };
  PairsShardRecord r;
  if (next() != kPairsFormat) {
    throw InputError(source, 1, Concat("not a pairs shard record (expected '", kPairsFormat, "')"));
  }
  auto f = fields("shard", 2);
  r.shard.index = static_cast<int>(number(f[1]));
  r.shard.count = static_cast<int>(number(f[2]));
  f = fields("range", 3);
  r.begin = number(f[1]);
  r.end = number(f[2]);
  r.total = number(f[3]);
  r.digest = fields("digest", 1)[1];
  const int64_t items = number(fields("items", 1)[1]);
  if (items > static_cast<int64_t>(lines.size()))
    throw InputError(source, at, "record is cut short");
  r.items.reserve(items);
  for (int64_t i = 0; i < items; ++i) {
    f = SplitString(next(), ' ');
    if (f.size() != 2 || f[0].empty() || f[1].empty()) {
      throw InputError(source, static_cast<int>(at), "expected '<id> <hash>'");
    }
    r.items.emplace_back(f[0], f[1]);
  }
  const int64_t yaml_lines = number(fields("dataset_yaml", 1)[1]);
  for (int64_t i = 0; i < yaml_lines; ++i) r.dataset_yaml_template += next() + "\n";
  if (next() != "end") throw InputError(source, static_cast<int>(at), "expected 'end'");
  if (r.shard.count < 1 || r.shard.index >= r.shard.count || r.begin > r.end || r.end > r.total ||
      r.end - r.begin != r.items.size()) {
    throw InputError(source, 2, "inconsistent shard, range and item count");
  }
  return r;
}

std::string SplitCountPlaceholder(const std::string& split) {
  return "{{bipm:pairs:" + split + "}}";
}

std::string FillPairsDatasetYaml(const std::string& dataset_yaml_template,
                                 const std::vector<PairRecord>& records) {
  std::map<std::string, int64_t> counts;
  for (const auto& r : records)
    if (r.status == "ok") ++counts[r.split];
  std::string out = dataset_yaml_template;
  static const std::regex placeholder(R"(\{\{bipm:pairs:([^}]*)\}\})");
  std::string filled;
  auto begin = std::sregex_iterator(out.begin(), out.end(), placeholder);
  size_t last = 0;
  for (auto it = begin; it != std::sregex_iterator(); ++it) {
    filled += out.substr(last, it->position() - last);
    filled += std::to_string(counts[(*it)[1].str()]);
    last = it->position() + it->length();
  }
  filled += out.substr(last);
  return filled;
}

FinalizeSummary FinalizePairsDataset(const DatasetWriter& writer,
                                     const std::vector<PairRecord>& records,
                                     const std::string& dataset_yaml_template) {
  FinalizeSummary summary;
  std::set<std::string> ids;
  for (const auto& r : records) ids.insert(r.id);
  for (const std::string& id : writer.StoredIds()) {
    if (ids.count(id)) continue;
    if (auto stale = writer.ReadRecord(id)) {
      writer.Remove(*stale);
      ++summary.removed_stale;
    }
  }
  for (const auto& r : records) {
    if (r.status == "ok") {
      ++summary.pairs_by_split[r.split];
    } else {
      ++summary.skipped;
      ++summary.skipped_by_reason[r.reason];
    }
  }
  // The shard records describe shards of this dataset, now merged (or
  // replaced by an unsharded run): without them a sharded dataset and an
  // unsharded one are the same files.
  std::error_code ec;
  fs::remove_all(writer.root() / kShardsDir, ec);
  writer.WriteText("manifest.csv", FormatManifestCsv(records));
  writer.WriteText("manifest.jsonl", FormatManifestJsonl(records));
  writer.WriteText("labels.geojson", FormatGeoJson(records));
  writer.WriteText("dataset.yaml", FillPairsDatasetYaml(dataset_yaml_template, records));
  return summary;
}

void MergeOptions::Validate() const {
  BIPM_CHECK(!dataset.empty(), "merge: the dataset directory is required");
  BIPM_CHECK(fs::is_directory(dataset), "merge: ", dataset.string(), " is not a directory");
  BIPM_CHECK(shards >= 0 && shards <= ShardSpec::kMaxShards, "merge: --shards must be in [0, ",
             ShardSpec::kMaxShards, "], got ", shards);
}

std::string MergeSummary::ToString() const {
  std::ostringstream out;
  if (complete) {
    out << "merge: " << kind << ", " << shards << " shards, " << items << " items complete";
    if (written) {
      out << "; dataset-level files written";
      if (finalize.removed_stale > 0)
        out << ", removed " << finalize.removed_stale << " stale items";
      for (const auto& [split, count] : finalize.pairs_by_split)
        out << "\n  " << split << ": " << count << " pairs";
      if (finalize.skipped > 0) out << "\n  skipped: " << finalize.skipped;
    } else {
      out << " (check only, nothing written)";
    }
    return out.str();
  }
  out << "merge: " << kind << ", " << shards << " shards: INCOMPLETE, nothing written";
  for (const auto& problem : problems) out << "\n  " << problem;
  if (!resubmit.empty()) {
    out << "\n  resubmit shards " << ShardList(resubmit) << " of " << shards
        << " (sbatch --array=" << ShardList(resubmit) << " ...)";
  }
  return out.str();
}

namespace {

// Shard records found in .shards/, by N then K.
std::map<int, std::map<int, fs::path>> FindShardRecords(const fs::path& dataset) {
  std::map<int, std::map<int, fs::path>> found;
  static const std::regex name(R"(([0-9]{1,6})-of-([0-9]{1,6})\.txt)");
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dataset / kShardsDir, ec)) {
    std::smatch m;
    const std::string file = entry.path().filename().string();
    if (!std::regex_match(file, m, name)) continue;
    found[std::stoi(m[2].str())][std::stoi(m[1].str())] = entry.path();
  }
  return found;
}

std::string FirstLine(const fs::path& path) {
  const std::string text = ReadFileToString(path);
  return text.substr(0, text.find('\n'));
}

MergeSummary MergePairsShards(const MergeOptions& options, int n,
                              const std::map<int, fs::path>& paths) {
  MergeSummary summary;
  summary.kind = "pairs";
  summary.shards = n;
  std::set<int> resubmit;
  std::vector<std::optional<PairsShardRecord>> records;
  // The digest most shards agree on is the work list; a shard with another
  // one ran with other inputs or options (or before they changed).
  const std::string digest = ReadShardRecords(
      n, paths,
      [n](const std::string& text, const std::string& path, int k) {
        PairsShardRecord record = ParseShardRecord(text, path);
        if (record.shard.index != k || record.shard.count != n) {
          throw InputError(path, 2, "record names another shard");
        }
        return record;
      },
      &records, &summary.problems);
  for (int k = 0; k < n; ++k)
    if (!records[k]) resubmit.insert(k);
  uint64_t total = 0;
  for (int k = 0; k < n; ++k) {
    if (!records[k]) continue;
    if (records[k]->digest != digest) {
      summary.problems.push_back(Concat("shard ", k, "/", n, ": made from other inputs or options ",
                                        "(work list ", records[k]->digest, ", the others' ", digest,
                                        ")"));
      resubmit.insert(k);
      records[k].reset();
      continue;
    }
    total = records[k]->total;
    const auto [begin, end] = ShardSpec{k, n}.Range(total);
    if (records[k]->begin != begin || records[k]->end != end) {
      summary.problems.push_back(Concat("shard ", k, "/", n, ": range [", records[k]->begin, ", ",
                                        records[k]->end, ") is not the block [", begin, ", ", end,
                                        ") of ", total, " items"));
      resubmit.insert(k);
      records[k].reset();
    }
  }
  summary.items = static_cast<int64_t>(total);

  // Every planned item committed with the planned hash and all its files.
  const DatasetWriter writer(options.dataset);
  std::vector<const std::pair<std::string, std::string>*> planned;
  std::vector<int> owner;
  for (int k = 0; k < n; ++k) {
    if (!records[k]) continue;
    for (const auto& item : records[k]->items) {
      planned.push_back(&item);
      owner.push_back(k);
    }
  }
  std::vector<PairRecord> stored(planned.size());
  std::vector<uint8_t> state(planned.size(), 0);  // 0 ok, 1 missing, 2 other hash, 3 files missing
  tbb::parallel_for(size_t{0}, planned.size(), [&](size_t i) {
    const std::optional<PairRecord> record = writer.ReadRecord(planned[i]->first);
    if (!record) {
      state[i] = 1;
    } else if (record->hash != planned[i]->second) {
      state[i] = 2;
    } else if (!writer.FilesPresent(*record)) {
      state[i] = 3;
    } else {
      stored[i] = *record;
    }
  });
  static const char* const kWhat[] = {"", "not committed", "committed with another hash",
                                      "with files missing"};
  std::map<int, std::map<int, std::pair<int64_t, std::string>>>
      bad;  // shard -> state -> (n, first)
  for (size_t i = 0; i < planned.size(); ++i) {
    if (state[i] == 0) continue;
    auto& entry = bad[owner[i]][state[i]];
    if (entry.first++ == 0) entry.second = planned[i]->first;
  }
  for (const auto& [k, states] : bad) {
    for (const auto& [s, entry] : states) {
      summary.problems.push_back(Concat("shard ", k, "/", n, ": ", entry.first, " items ", kWhat[s],
                                        " (first: ", entry.second, ")"));
    }
    resubmit.insert(k);
  }
  summary.resubmit.assign(resubmit.begin(), resubmit.end());
  if (!summary.resubmit.empty()) return summary;

  // All shards agree: check that their blocks are the whole work list, each
  // item once (the digest covers every id in order).
  PairsWorkListDigest check;
  std::set<std::string> unique;
  for (const auto* item : planned) {
    check.AddId(item->first);
    unique.insert(item->first);
  }
  if (planned.size() != total || unique.size() != total ||
      check.Finish(records[0]->dataset_yaml_template) != digest) {
    summary.problems.push_back(Concat("the shards' items (", planned.size(), ", ", unique.size(),
                                      " distinct) are not the work list of ", total,
                                      " items they were planned from"));
    for (int k = 0; k < n; ++k) summary.resubmit.push_back(k);
    return summary;
  }
  summary.complete = true;
  if (options.check_only) return summary;
  const int removed = writer.RemoveTemporaries();
  if (removed > 0) LogInfo("merge: removed ", removed, " temporary files of interrupted runs");
  summary.finalize = FinalizePairsDataset(writer, stored, records[0]->dataset_yaml_template);
  summary.written = true;
  return summary;
}

}  // namespace

MergeSummary MergeShards(const MergeOptions& options,
                         const std::map<std::string, ShardMerger>& mergers) {
  options.Validate();
  const auto found = FindShardRecords(options.dataset);
  BIPM_CHECK(!found.empty(), "merge: no shard records in ", (options.dataset / kShardsDir).string(),
             " (nothing to merge: run the shards with --shard K/N first, or the dataset is "
             "already merged)");
  int n = options.shards;
  if (n == 0) {
    if (found.size() > 1) {
      std::string counts;
      for (const auto& [count, records] : found)
        counts += Concat(counts.empty() ? "" : ", ", count);
      throw Error(Concat("merge: shard records for several shard counts N (", counts, ") in ",
                         (options.dataset / kShardsDir).string(), "; say which with --shards N"));
    }
    n = found.begin()->first;
  }
  static const std::map<int, fs::path> kNone;
  const auto it = found.find(n);
  const std::map<int, fs::path>& paths = it == found.end() ? kNone : it->second;
  std::string format = kPairsFormat;
  if (!paths.empty()) format = FirstLine(paths.begin()->second);
  if (format == kPairsFormat) return MergePairsShards(options, n, paths);
  const auto merger = mergers.find(format);
  if (merger != mergers.end()) {
    const ShardMergeResult result = merger->second(options.dataset, n, paths, options.check_only);
    MergeSummary summary;
    // "bipm-ipm-shard 1" -> "ipm"
    const size_t dash = format.find('-'), second = format.find('-', dash + 1);
    summary.kind = format.substr(dash + 1, second - dash - 1);
    summary.shards = n;
    summary.items = result.items;
    summary.complete = result.complete;
    summary.written = result.complete && !options.check_only;
    summary.resubmit = result.resubmit;
    summary.problems = result.problems;
    return summary;
  }
  throw InputError(paths.begin()->second.string(), 1,
                   Concat("unknown shard record '", format, "'"));
}

}  // namespace bipm
