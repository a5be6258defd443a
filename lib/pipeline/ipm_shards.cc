#include "pipeline/ipm_shards.h"

#include <optional>

#include "core/error.h"
#include "core/files.h"

namespace bipm {

std::string FormatIpmShardRecord(const IpmShardRecord& r) {
  std::string out =
      Concat(kIpmShardFormat, "\nshard ", r.shard.index, " ", r.shard.count, "\nrange ", r.begin,
             " ", r.end, " ", r.total, "\ndigest ", r.digest, "\nrows ", r.rows.size(), "\n");
  for (const auto& row : r.rows) out += row + "\n";
  std::vector<std::string> lines = SplitString(r.yaml_template, '\n');
  if (!lines.empty() && lines.back().empty()) lines.pop_back();
  out += Concat("ipm_yaml ", lines.size(), "\n");
  for (const auto& line : lines) out += line + "\n";
  return out + "end\n";
}

IpmShardRecord ParseIpmShardRecord(const std::string& text, const std::string& source) {
  const std::vector<std::string> lines = SplitString(text, '\n');
  size_t at = 0;
  auto next = [&]() -> const std::string& {
    if (at >= lines.size())
      throw InputError(source, static_cast<int64_t>(at), "record is cut short");
    return lines[at++];
  };
  auto numbers = [&](const std::string& key, size_t n) {
    const std::vector<std::string> f = SplitString(next(), ' ');
    std::vector<int64_t> values(n);
    if (f.size() != n + 1 || f[0] != key) {
      throw InputError(source, static_cast<int64_t>(at), Concat("expected '", key, "'"));
    }
    for (size_t i = 0; i < n; ++i) {
      if (!ParseInt64(f[i + 1], &values[i]) || values[i] < 0) {
        throw InputError(source, static_cast<int64_t>(at), Concat("bad number '", f[i + 1], "'"));
      }
    }
    return values;
  };
  IpmShardRecord r;
  if (next() != kIpmShardFormat) throw InputError(source, 1, "not an ipm shard record");
  auto v = numbers("shard", 2);
  r.shard = ShardSpec{static_cast<int>(v[0]), static_cast<int>(v[1])};
  v = numbers("range", 3);
  r.begin = v[0], r.end = v[1], r.total = v[2];
  {
    const std::vector<std::string> f = SplitString(next(), ' ');
    if (f.size() != 2 || f[0] != "digest") throw InputError(source, 4, "expected 'digest'");
    r.digest = f[1];
  }
  const int64_t rows = numbers("rows", 1)[0];
  for (int64_t i = 0; i < rows; ++i) r.rows.push_back(next());
  const int64_t yaml_lines = numbers("ipm_yaml", 1)[0];
  for (int64_t i = 0; i < yaml_lines; ++i) r.yaml_template += next() + "\n";
  if (next() != "end") throw InputError(source, static_cast<int64_t>(at), "expected 'end'");
  return r;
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
  ShardMergeResult result;
  std::vector<std::optional<IpmShardRecord>> records;
  const std::string digest = ReadShardRecords(
      n, paths,
      [](const std::string& text, const std::string& path, int) {
        return ParseIpmShardRecord(text, path);
      },
      &records, &result.problems);
  std::vector<std::string> rows;
  for (int k = 0; k < n; ++k) {
    if (!records[k]) {
      result.resubmit.push_back(k);
      continue;
    }
    const IpmShardRecord& r = *records[k];
    std::string problem;
    const auto [begin, end] = ShardSpec{k, n}.Range(static_cast<size_t>(r.total));
    if (r.digest != digest) {
      problem = "made from other inputs or options";
    } else if (r.shard.index != k || r.shard.count != n || r.begin != static_cast<int64_t>(begin) ||
               r.end != static_cast<int64_t>(end)) {
      problem = "record names another block of the frames";
    } else {
      result.items = r.total;
      int64_t missing = 0;
      std::string first;
      for (const auto& row : r.rows) {
        const std::string ts = row.substr(0, row.find(','));
        std::error_code ec;
        if (!fs::is_regular_file(out / "ipm" / (ts + ".png"), ec) ||
            !fs::is_regular_file(out / "mask" / (ts + ".png"), ec)) {
          if (missing++ == 0) first = ts;
        }
      }
      if (missing > 0)
        problem = Concat(missing, " frames with images missing (first: ", first, ")");
      if (k == 0 && !fs::is_regular_file(out / "density.png")) problem = "density.png missing";
    }
    if (!problem.empty()) {
      result.problems.push_back(Concat("shard ", k, "/", n, ": ", problem));
      result.resubmit.push_back(k);
      continue;
    }
    rows.insert(rows.end(), r.rows.begin(), r.rows.end());
  }
  if (!result.resubmit.empty()) return result;
  result.complete = true;
  if (!check_only) FinalizeIpmOutput(out, rows, records[0]->yaml_template);
  return result;
}

}  // namespace bipm
