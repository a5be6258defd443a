#include "pipeline/ipm_shards.h"

#include <optional>

#include "core/error.h"
#include "core/files.h"

namespace bipm {

ShardRecord ToShardRecord(const IpmShardRecord& r) {
  ShardRecord out;
  out.stage = kIpmStage;
  out.shard = r.shard;
  out.digest = r.digest;
  out.begin = r.begin;
  out.end = r.end;
  out.items = r.total;
  YAML::Node rows(YAML::NodeType::Sequence);
  for (const std::string& row : r.rows) {
    const std::string ts = row.substr(0, row.find(','));
    out.files.push_back("ipm/" + ts + ".png");
    out.files.push_back("mask/" + ts + ".png");
    rows.push_back(row);
  }
  // Only shard 0 writes it (core/shard.h: shards write disjoint files).
  if (r.shard.index == 0) out.files.push_back("density.png");
  out.payload["rows"] = rows;
  out.payload["ipm_yaml"] = r.yaml_template;
  return out;
}

IpmShardRecord IpmShardRecordFrom(const ShardRecord& record, const std::string& source) {
  if (record.stage != kIpmStage) {
    throw InputError(source, Concat("a shard record of ", record.stage, ", not of ipm"));
  }
  IpmShardRecord r;
  r.shard = record.shard;
  r.begin = record.begin;
  r.end = record.end;
  r.total = record.items;
  r.digest = record.digest;
  const YAML::Node& payload = record.payload;
  try {
    if (!payload.IsMap() || !payload["rows"].IsSequence() || !payload["ipm_yaml"]) {
      throw InputError(source, "ipm shard record without payload 'rows' and 'ipm_yaml'");
    }
    r.rows = payload["rows"].as<std::vector<std::string>>();
    r.yaml_template = payload["ipm_yaml"].as<std::string>();
  } catch (const YAML::Exception& e) {
    throw InputError(source, e.mark.line + 1, Concat("bad ipm payload: ", e.msg));
  }
  if (static_cast<int64_t>(r.rows.size()) != r.end - r.begin) {
    throw InputError(
        source, Concat("range [", r.begin, ", ", r.end, ") but ", r.rows.size(), " rows listed"));
  }
  return r;
}

std::string FormatIpmShardRecord(const IpmShardRecord& r) { return ToShardRecord(r).ToYaml(); }

IpmShardRecord ParseIpmShardRecord(const std::string& text, const std::string& source) {
  return IpmShardRecordFrom(ShardRecord::Parse(text, source), source);
}

void FinalizeIpmOutput(const fs::path& out, const std::vector<std::string>& rows,
                       const std::string& ipm_yaml_template) {
  std::string csv = "timestamp,h00,h01,h02,h10,h11,h12,h20,h21,h22\n";
  for (const auto& row : rows) csv += row + "\n";
  std::string yaml = ipm_yaml_template;
  const size_t at = yaml.find(kFramesWrittenPlaceholder);
  BIPM_CHECK(at != std::string::npos, "ipm: ipm.yaml template without frames_written");
  yaml.replace(at, std::string(kFramesWrittenPlaceholder).size(), std::to_string(rows.size()));
  std::error_code ec;
  fs::remove_all(out / kShardsDir, ec);
  WriteFileAtomic(out / "homographies.csv", csv);
  WriteFileAtomic(out / "ipm.yaml", yaml);
}

ShardMergeResult MergeIpmShards(const fs::path& out, int n, const std::map<int, fs::path>& paths,
                                bool check_only) {
  std::vector<std::optional<ShardRecord>> blocks;
  ShardMergeResult result = CheckShardBlock(out, n, paths, kIpmStage, &blocks);
  std::vector<std::optional<IpmShardRecord>> records(n);
  std::vector<std::string> rows;
  for (int k = 0; k < n; ++k) {
    if (!blocks[k]) continue;
    try {
      records[k] = IpmShardRecordFrom(*blocks[k], paths.at(k).string());
      rows.insert(rows.end(), records[k]->rows.begin(), records[k]->rows.end());
    } catch (const Error& e) {
      result.Fail(k, n, e.what());
    }
  }
  if (!result.resubmit.empty()) return result;
  result.complete = true;
  if (!check_only) FinalizeIpmOutput(out, rows, records[0]->yaml_template);
  return result;
}

}  // namespace bipm
