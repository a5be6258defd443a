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
  const std::string text = Concat(o.model.string(), "|", o.dataset.string(), "|", o.split, "|",
                                  o.max_pairs, "|", o.bands, "|", o.paint_threshold, "|",
                                  o.paint_contrast, "|", o.report_images, "|", o.pipeline_tokens);
  char buffer[17];
  std::snprintf(buffer, sizeof(buffer), "%016llx",
                static_cast<unsigned long long>(Fnv1a64(text.data(), text.size(), h)));
  return buffer;
}

// One "pair" line: id, then its values, band values and marking counts,
// each list preceded by its length.
std::string PairLine(const EvalRecord& record) {
  std::string out = Concat(record.id, " values ", record.values.size());
  for (const auto& [key, v] : record.values) out += Concat(" ", key, " ", Exact(v));
  out += Concat(" bands ", record.band_values.size());
  for (const auto& [key, values] : record.band_values) {
    out += Concat(" ", key, " ", values.size());
    for (double v : values) out += " " + Exact(v);
  }
  out += Concat(" marks ", record.marks.size());
  for (const auto& kind : record.marks) {
    out += Concat(" ", kind.size());
    for (const MarkingCounts& c : kind) out += Concat(" ", c.tp, " ", c.fp, " ", c.fn);
  }
  return out + "\n";
}

struct EvalShardRecord {
  EvalOptions options;
  int64_t begin = 0, end = 0, total = 0, skipped = 0;
  std::string digest;
  double wall = 0, network = 0;
  std::vector<std::shared_ptr<EvalRecord>> items;
};

// The lines of a record, read in order; errors name the line just read.
class RecordLines {
 public:
  RecordLines(const std::string& text, const std::string& source)
      : lines_(SplitString(text, '\n')), source_(source) {}

  const std::string& Next() {
    if (at_ >= lines_.size()) throw Fail("record is cut short");
    return lines_[at_++];
  }
  // The rest of the next line, which must be "<key> ...".
  std::string Value(const std::string& key) {
    const std::string& line = Next();
    if (line.compare(0, key.size() + 1, key + " ") != 0) {
      throw Fail(Concat("expected '", key, "'"));
    }
    return line.substr(key.size() + 1);
  }
  // The n integers of the next line "<key> i1 ... in".
  std::vector<int64_t> Ints(const std::string& key, size_t n) {
    const std::vector<std::string> f = SplitString(Value(key), ' ');
    std::vector<int64_t> v(n);
    if (f.size() != n) throw Fail("wrong field count");
    for (size_t i = 0; i < n; ++i) {
      if (!ParseInt64(f[i], &v[i])) throw Fail("bad number");
    }
    return v;
  }
  InputError Fail(const std::string& what) const {
    return InputError(source_, static_cast<int64_t>(at_), what);
  }
  const std::string& source() const { return source_; }

 private:
  std::vector<std::string> lines_;
  std::string source_;
  size_t at_ = 0;
};

// The fields of one pair line, read in order.
class PairFields {
 public:
  PairFields(const std::string& line, const RecordLines& lines)
      : fields_(SplitString(line, ' ')), lines_(lines) {}

  const std::string& Next() {
    if (i_ >= fields_.size()) throw lines_.Fail("pair line cut short");
    return fields_[i_++];
  }
  int64_t Count() {
    int64_t n = 0;
    if (!ParseInt64(Next(), &n) || n < 0 || n > 100000) throw lines_.Fail("bad count");
    return n;
  }
  double Number() { return ParseExact(Next(), lines_.source()); }
  void Expect(const std::string& word) {
    if (Next() != word) throw lines_.Fail(Concat("expected ", word));
  }
  bool done() const { return i_ == fields_.size(); }

 private:
  std::vector<std::string> fields_;
  const RecordLines& lines_;
  size_t i_ = 0;
};

// The inverse of PairLine.
std::shared_ptr<EvalRecord> ParsePairLine(const std::string& line, const RecordLines& lines) {
  PairFields f(line, lines);
  auto record = std::make_shared<EvalRecord>();
  record->id = f.Next();
  f.Expect("values");
  for (int64_t n = f.Count(), k = 0; k < n; ++k) {
    const std::string key = f.Next();
    record->values[key] = f.Number();
  }
  f.Expect("bands");
  for (int64_t n = f.Count(), k = 0; k < n; ++k) {
    const std::string key = f.Next();
    std::vector<double>& values = record->band_values[key];
    for (int64_t m = f.Count(), b = 0; b < m; ++b) values.push_back(f.Number());
  }
  f.Expect("marks");
  for (int64_t n = f.Count(), k = 0; k < n; ++k) {
    std::vector<MarkingCounts>& kind = record->marks.emplace_back();
    for (int64_t m = f.Count(), b = 0; b < m; ++b) {
      MarkingCounts c;
      if (!ParseInt64(f.Next(), &c.tp) || !ParseInt64(f.Next(), &c.fp) ||
          !ParseInt64(f.Next(), &c.fn)) {
        throw lines.Fail("bad marking counts");
      }
      kind.push_back(c);
    }
  }
  if (!f.done()) throw lines.Fail("trailing fields");
  return record;
}

// The header lines up to "pairs": block, digest, counts, timing, options.
void ParseRecordHeader(RecordLines& lines, EvalShardRecord* r) {
  if (lines.Next() != kEvalShardFormat)
    throw InputError(lines.source(), 1, "not an eval shard record");
  auto v = lines.Ints("shard", 2);
  r->options.shard = ShardSpec{static_cast<int>(v[0]), static_cast<int>(v[1])};
  v = lines.Ints("range", 3);
  r->begin = v[0], r->end = v[1], r->total = v[2];
  r->digest = lines.Value("digest");
  r->skipped = lines.Ints("skipped", 1)[0];
  {
    const std::vector<std::string> f = SplitString(lines.Value("seconds"), ' ');
    if (f.size() != 2) throw lines.Fail("bad seconds");
    r->wall = ParseExact(f[0], lines.source());
    r->network = ParseExact(f[1], lines.source());
  }
  r->options.model = lines.Value("model");
  r->options.dataset = lines.Value("dataset");
  r->options.split = lines.Value("split");
  v = lines.Ints("numbers", 6);
  r->options.max_pairs = static_cast<int>(v[0]);
  r->options.bands = static_cast<int>(v[1]);
  r->options.paint_threshold = static_cast<int>(v[2]);
  r->options.paint_contrast = static_cast<int>(v[3]);
  r->options.report_images = static_cast<int>(v[4]);
  r->options.pipeline_tokens = static_cast<int>(v[5]);
}

EvalShardRecord ParseEvalShardRecord(const std::string& text, const std::string& source) {
  RecordLines lines(text, source);
  EvalShardRecord r;
  ParseRecordHeader(lines, &r);
  const int64_t pairs = lines.Ints("pairs", 1)[0];
  for (int64_t p = 0; p < pairs; ++p) {
    const std::string& line = lines.Next();
    r.items.push_back(ParsePairLine(line, lines));
  }
  if (lines.Next() != "end") throw lines.Fail("expected 'end'");
  r.options.shard = ShardSpec();
  return r;
}

// Why shard k of n cannot be merged ("" when it can): another run's record,
// another block, or images missing from out.
std::string ShardProblem(const fs::path& out, int k, int n, const EvalShardRecord& r,
                         const std::string& digest) {
  const auto [begin, end] = ShardSpec{k, n}.Range(static_cast<size_t>(r.total));
  if (r.digest != digest) return "made from other inputs or options";
  if (r.begin != static_cast<int64_t>(begin) || r.end != static_cast<int64_t>(end)) {
    return "record names another block of the pairs";
  }
  for (const auto& item : r.items) {
    if (!fs::is_regular_file(out / "pairs" / (item->id + ".png")) ||
        !fs::is_regular_file(out / "generated" / (item->id + ".png"))) {
      return Concat("images of pair ", item->id, " missing");
    }
  }
  return "";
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

// Line based: header lines, one "pair" line per evaluated pair, "end".
void WriteEvalShardRecord(const EvalOptions& o, const std::vector<std::string>& ids,
                          const std::vector<std::shared_ptr<EvalRecord>>& records, int skipped,
                          double wall, double network_seconds) {
  const auto [begin, end] = o.shard.Range(ids.size());
  std::string out =
      Concat(kEvalShardFormat, "\nshard ", o.shard.index, " ", o.shard.count, "\nrange ", begin,
             " ", end, " ", ids.size(), "\ndigest ", OptionsDigest(o, ids), "\nskipped ", skipped,
             "\nseconds ", Exact(wall), " ", Exact(network_seconds), "\nmodel ", o.model.string(),
             "\ndataset ", o.dataset.string(), "\nsplit ", o.split, "\nnumbers ", o.max_pairs, " ",
             o.bands, " ", o.paint_threshold, " ", o.paint_contrast, " ", o.report_images, " ",
             o.pipeline_tokens, "\npairs ", records.size(), "\n");
  for (const auto& record : records) out += PairLine(*record);
  out += "end\n";
  CreateDirectories(o.out / kShardsDir);
  WriteFileAtomic(o.out / ShardRecordName(o.shard), out);
}

ShardMergeResult MergeEvalShards(const fs::path& out, int n, const std::map<int, fs::path>& paths,
                                 bool check_only) {
  ShardMergeResult result;
  std::vector<std::optional<EvalShardRecord>> records;
  const std::string digest = ReadShardRecords(
      n, paths,
      [](const std::string& text, const std::string& path, int) {
        return ParseEvalShardRecord(text, path);
      },
      &records, &result.problems);
  std::vector<std::shared_ptr<EvalRecord>> done;
  EvalRunFacts facts;
  for (int k = 0; k < n; ++k) {
    const std::string problem =
        records[k] ? ShardProblem(out, k, n, *records[k], digest) : std::string();
    if (!records[k] || !problem.empty()) {
      if (!problem.empty()) result.problems.push_back(Concat("shard ", k, "/", n, ": ", problem));
      result.resubmit.push_back(k);
      continue;
    }
    const EvalShardRecord& r = *records[k];
    result.items = r.total;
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
