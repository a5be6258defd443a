#include "pipeline/eval_shards.h"

#include <cstdio>
#include <cstdlib>
#include <optional>

#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/shard.h"
#include "infer/generator.h"
#include "pipeline/eval_results.h"

namespace bipm {
namespace {

namespace fs = std::filesystem;

// Doubles as C99 hex floats: exact, so a merge aggregates the very values an
// unsharded run does (NaN and inf round-trip through strtod too).
std::string Exact(double v) {
  char buffer[48];
  std::snprintf(buffer, sizeof(buffer), "%a", v);
  return buffer;
}

double ParseExact(const std::string& text, const std::string& source) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size()) {
    throw InputError(source, Concat("bad number '", text, "'"));
  }
  return v;
}

// Digest of the inputs and options of a sharded run: shards of different
// runs are not merged.
std::string OptionsDigest(const EvalOptions& o, const std::vector<std::string>& ids) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (const auto& id : ids) {
    h = Fnv1a64(id.data(), id.size(), h);
    h = Fnv1a64("\n", 1, h);
  }
  const std::string text = FieldsDescribe(o);
  char buffer[17];
  std::snprintf(buffer, sizeof(buffer), "%016llx",
                static_cast<unsigned long long>(Fnv1a64(text.data(), text.size(), h)));
  return buffer;
}

// One evaluated pair as the payload holds it: its values, band values and
// marking counts, every double exact.
YAML::Node PairNode(const EvalRecord& record) {
  YAML::Node node;
  node["id"] = record.id;
  YAML::Node values(YAML::NodeType::Map);
  for (const auto& [key, v] : record.values) values[key] = Exact(v);
  node["values"] = values;
  YAML::Node bands(YAML::NodeType::Map);
  for (const auto& [key, list] : record.band_values) {
    YAML::Node band(YAML::NodeType::Sequence);
    for (double v : list) band.push_back(Exact(v));
    band.SetStyle(YAML::EmitterStyle::Flow);
    bands[key] = band;
  }
  node["bands"] = bands;
  YAML::Node marks(YAML::NodeType::Sequence);
  for (const auto& kind : record.marks) {
    YAML::Node counts(YAML::NodeType::Sequence);
    for (const MarkingCounts& c : kind) {
      YAML::Node triple(YAML::NodeType::Sequence);
      triple.push_back(c.tp);
      triple.push_back(c.fp);
      triple.push_back(c.fn);
      counts.push_back(triple);
    }
    counts.SetStyle(YAML::EmitterStyle::Flow);
    marks.push_back(counts);
  }
  node["marks"] = marks;
  return node;
}

// The inverse of PairNode.
std::shared_ptr<EvalRecord> ParsePairNode(const YAML::Node& node, const std::string& source) {
  auto record = std::make_shared<EvalRecord>();
  record->id = node["id"].as<std::string>();
  for (const auto& entry : node["values"]) {
    record->values[entry.first.as<std::string>()] =
        ParseExact(entry.second.as<std::string>(), source);
  }
  for (const auto& entry : node["bands"]) {
    std::vector<double>& values = record->band_values[entry.first.as<std::string>()];
    for (const YAML::Node& v : entry.second)
      values.push_back(ParseExact(v.as<std::string>(), source));
  }
  for (const YAML::Node& kind : node["marks"]) {
    std::vector<MarkingCounts>& counts = record->marks.emplace_back();
    for (const YAML::Node& triple : kind) {
      if (!triple.IsSequence() || triple.size() != 3) {
        throw InputError(source, triple.Mark().line + 1, "expected marking counts [tp, fp, fn]");
      }
      MarkingCounts c;
      c.tp = triple[0].as<int64_t>();
      c.fp = triple[1].as<int64_t>();
      c.fn = triple[2].as<int64_t>();
      counts.push_back(c);
    }
  }
  return record;
}

struct EvalShardRecord {
  EvalOptions options;
  int64_t skipped = 0;
  double wall = 0, network = 0;
  std::vector<std::shared_ptr<EvalRecord>> items;
};

// The eval payload of a record checked by CheckShardBlock.
EvalShardRecord ParseEvalPayload(const ShardRecord& record, const std::string& source) {
  EvalShardRecord r;
  const YAML::Node& p = record.payload;
  try {
    if (!p.IsMap() || !p["options"].IsMap() || !p["pairs"].IsSequence()) {
      throw InputError(source, "eval shard record without payload 'options' and 'pairs'");
    }
    r.skipped = p["skipped"].as<int64_t>();
    const auto seconds = p["seconds"].as<std::vector<std::string>>();
    if (seconds.size() != 2) throw InputError(source, "'seconds' is not [wall, network]");
    r.wall = ParseExact(seconds[0], source);
    r.network = ParseExact(seconds[1], source);
    try {
      FieldsFromYaml(p["options"], &r.options);
    } catch (const Error& e) {
      throw InputError(source, e.what());
    }
    for (const YAML::Node& pair : p["pairs"]) r.items.push_back(ParsePairNode(pair, source));
  } catch (const YAML::Exception& e) {
    throw InputError(source, e.mark.line + 1, Concat("bad eval payload: ", e.msg));
  }
  return r;
}

// The result files of the merged shards, as an unsharded run writes them
// (the dataset's ground truth is looked up again); removes the records.
void WriteMergedResults(const fs::path& out, const EvalShardRecord& first,
                        const std::vector<std::shared_ptr<EvalRecord>>& done, EvalRunFacts facts) {
  EvalOptions options = first.options;
  options.out = out;
  const GeneratorDatasetSpec spec = ReadGeneratorDatasetSpec(options.dataset / "dataset.yaml");
  facts.has_gt = fs::is_directory(options.dataset / (options.split + "_gt"));
  facts.has_gtmark =
      facts.has_gt && fs::is_directory(options.dataset / (options.split + "_gtmark"));
  // The report shows the first pairs: their paired images are on disk.
  for (int i = 0; i < static_cast<int>(done.size()) && i < options.report_images; ++i) {
    done[i]->paired_png = ReadFileBytes(out / "pairs" / (done[i]->id + ".png"));
  }
  std::error_code ec;
  fs::remove_all(out / kShardsDir, ec);
  WriteEvalResults(options, spec, done, facts);
}

}  // namespace

// A ShardRecord of stage "eval": files generated/<id>.png and pairs/<id>.png
// of each evaluated pair; payload its skipped count, timing ("seconds":
// wall, network), options and evaluated pairs.
void WriteEvalShardRecord(const EvalOptions& o, const std::vector<std::string>& ids,
                          const std::vector<std::shared_ptr<EvalRecord>>& records, int skipped,
                          double wall, double network_seconds) {
  const auto [begin, end] = o.shard.Range(ids.size());
  ShardRecord r;
  r.stage = kEvalStage;
  r.shard = o.shard;
  r.digest = OptionsDigest(o, ids);
  r.begin = static_cast<int64_t>(begin);
  r.end = static_cast<int64_t>(end);
  r.items = static_cast<int64_t>(ids.size());
  r.payload["skipped"] = skipped;
  YAML::Node seconds(YAML::NodeType::Sequence);
  seconds.push_back(Exact(wall));
  seconds.push_back(Exact(network_seconds));
  seconds.SetStyle(YAML::EmitterStyle::Flow);
  r.payload["seconds"] = seconds;
  const YAML::Node options = YAML::Load(FieldsToYaml(o, ""));
  r.payload["options"] = options;
  YAML::Node pairs(YAML::NodeType::Sequence);
  for (const auto& record : records) {
    r.files.push_back("generated/" + record->id + ".png");
    r.files.push_back("pairs/" + record->id + ".png");
    pairs.push_back(PairNode(*record));
  }
  r.payload["pairs"] = pairs;
  WriteShardRecord(o.out, r);
}

ShardMergeResult MergeEvalShards(const fs::path& out, int n, const std::map<int, fs::path>& paths,
                                 bool check_only) {
  std::vector<std::optional<ShardRecord>> blocks;
  ShardMergeResult result = CheckShardBlock(out, n, paths, kEvalStage, &blocks);
  std::vector<std::optional<EvalShardRecord>> records(n);
  std::vector<std::shared_ptr<EvalRecord>> done;
  EvalRunFacts facts;
  for (int k = 0; k < n; ++k) {
    if (!blocks[k]) continue;
    try {
      records[k] = ParseEvalPayload(*blocks[k], paths.at(k).string());
    } catch (const Error& e) {
      result.Fail(k, n, e.what());
      continue;
    }
    const EvalShardRecord& r = *records[k];
    facts.skipped += static_cast<int>(r.skipped);
    facts.wall_seconds += r.wall;
    facts.network_seconds += r.network;
    done.insert(done.end(), r.items.begin(), r.items.end());
  }
  if (!result.resubmit.empty()) return result;
  if (done.empty()) {
    result.problems.push_back("every pair failed in every shard");
    return result;
  }
  result.complete = true;
  if (check_only) return result;
  WriteMergedResults(out, *records[0], done, facts);
  return result;
}

}  // namespace bipm
