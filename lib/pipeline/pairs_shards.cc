#include "pipeline/pairs_shards.h"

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

ShardRecord ToShardRecord(const PairsShardRecord& r) {
  ShardRecord out;
  out.stage = kPairsStage;
  out.shard = r.shard;
  out.digest = r.digest;
  out.begin = static_cast<int64_t>(r.begin);
  out.end = static_cast<int64_t>(r.end);
  out.items = static_cast<int64_t>(r.total);
  // No files: an item's files are listed in its own record (.items/<id>.json),
  // which the merge reads to check the item's hash and files.
  YAML::Node items(YAML::NodeType::Sequence);
  for (const auto& [id, hash] : r.items) {
    YAML::Node item(YAML::NodeType::Sequence);
    item.push_back(id);
    item.push_back(hash);
    item.SetStyle(YAML::EmitterStyle::Flow);
    items.push_back(item);
  }
  out.payload["items"] = items;
  out.payload["dataset_yaml"] = r.dataset_yaml_template;
  return out;
}

PairsShardRecord FromShardRecord(const ShardRecord& record, const std::string& source) {
  if (record.stage != kPairsStage) {
    throw InputError(source, Concat("a shard record of ", record.stage, ", not of pairs"));
  }
  PairsShardRecord r;
  r.shard = record.shard;
  r.begin = static_cast<uint64_t>(record.begin);
  r.end = static_cast<uint64_t>(record.end);
  r.total = static_cast<uint64_t>(record.items);
  r.digest = record.digest;
  const YAML::Node& payload = record.payload;
  try {
    if (!payload.IsMap() || !payload["items"].IsSequence() || !payload["dataset_yaml"]) {
      throw InputError(source, "pairs shard record without payload 'items' and 'dataset_yaml'");
    }
    r.items.reserve(payload["items"].size());
    for (const YAML::Node& item : payload["items"]) {
      if (!item.IsSequence() || item.size() != 2) {
        throw InputError(source, item.Mark().line + 1, "expected an item [id, hash]");
      }
      r.items.emplace_back(item[0].as<std::string>(), item[1].as<std::string>());
    }
    r.dataset_yaml_template = payload["dataset_yaml"].as<std::string>();
  } catch (const YAML::Exception& e) {
    throw InputError(source, e.mark.line + 1, Concat("bad pairs payload: ", e.msg));
  }
  if (r.end - r.begin != r.items.size()) {
    throw InputError(
        source, Concat("range [", r.begin, ", ", r.end, ") but ", r.items.size(), " items listed"));
  }
  return r;
}

std::string FormatShardRecord(const PairsShardRecord& record) {
  return ToShardRecord(record).ToYaml();
}

PairsShardRecord ParseShardRecord(const std::string& text, const std::string& source) {
  return FromShardRecord(ShardRecord::Parse(text, source), source);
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

MergeSummary MergePairsShards(const MergeOptions& options, int n,
                              const std::map<int, fs::path>& paths) {
  MergeSummary summary;
  summary.kind = kPairsStage;
  summary.shards = n;
  std::vector<std::optional<ShardRecord>> blocks;
  ShardMergeResult block = CheckShardBlock(options.dataset, n, paths, kPairsStage, &blocks);
  std::vector<std::optional<PairsShardRecord>> records(n);
  for (int k = 0; k < n; ++k) {
    if (!blocks[k]) continue;
    try {
      records[k] = FromShardRecord(*blocks[k], paths.at(k).string());
    } catch (const Error& e) {
      block.Fail(k, n, e.what());
    }
  }
  const uint64_t total = static_cast<uint64_t>(block.items);
  summary.items = block.items;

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
      block.Fail(k, n, Concat(entry.first, " items ", kWhat[s], " (first: ", entry.second, ")"));
    }
  }
  summary.problems = block.problems;
  summary.resubmit = block.resubmit;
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
      check.Finish(records[0]->dataset_yaml_template) != records[0]->digest) {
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
  // The stage the records are of; without a readable record, the pairs
  // merger names every shard's problem.
  std::string stage = ShardRecordsStage(paths);
  if (stage.empty() || stage == kPairsStage) return MergePairsShards(options, n, paths);
  const auto merger = mergers.find(stage);
  if (merger == mergers.end()) {
    throw InputError(paths.begin()->second.string(),
                     Concat("shard record of unknown stage '", stage, "'"));
  }
  const ShardMergeResult result = merger->second(options.dataset, n, paths, options.check_only);
  MergeSummary summary;
  summary.kind = stage;
  summary.shards = n;
  summary.items = result.items;
  summary.complete = result.complete;
  summary.written = result.complete && !options.check_only;
  summary.resubmit = result.resubmit;
  summary.problems = result.problems;
  return summary;
}

}  // namespace bipm
