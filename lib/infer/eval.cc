#include "infer/eval.h"

#include <tbb/parallel_pipeline.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "infer/eval_metrics.h"
#include "infer/eval_results.h"
#include "infer/generator.h"

namespace bipm {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// A pair flowing through the pipeline: its images until they are written,
// and the record it leaves for the result files.
struct Item : EvalRecord {
  int index = 0;  // position in the sorted ids
  bool skip = false;
  std::string error;
  EvalImages images;
};

cv::Mat ReadImage(const fs::path& path, int flags, int rows, int cols) {
  cv::Mat m = cv::imread(path.string(), flags);
  if (m.empty()) throw InputError(path.string(), "cannot read image");
  if (m.rows != rows || m.cols != cols) {
    throw InputError(path.string(),
                     Concat("size ", m.cols, "x", m.rows, ", expected ", cols, "x", rows));
  }
  return m;
}

}  // namespace

void EvalOptions::Validate() const {
  BIPM_CHECK(!model.empty(), "eval: --model is required");
  BIPM_CHECK(!dataset.empty(), "eval: --dataset is required");
  BIPM_CHECK(!out.empty(), "eval: --out is required");
  BIPM_CHECK(!split.empty() && split.find('/') == std::string::npos, "eval: bad --split '", split,
             "'");
  BIPM_CHECK(max_pairs >= 0, "eval: --max-pairs must be >= 0");
  BIPM_CHECK(bands >= 1 && bands <= 64, "eval: --bands must be in 1..64");
  BIPM_CHECK(paint_threshold >= 0 && paint_threshold <= 255, "eval: --paint-threshold 0..255");
  BIPM_CHECK(paint_contrast >= 0 && paint_contrast <= 255, "eval: --paint-contrast 0..255");
  BIPM_CHECK(report_images >= 0 && report_images <= 1000, "eval: --report-images 0..1000");
  BIPM_CHECK(pipeline_tokens >= 1 && pipeline_tokens <= 64, "eval: --tokens 1..64");
  shard.Validate("eval");
}

namespace {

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

// Line based: header lines, one "pair" line per evaluated pair, "end".
void WriteEvalShardRecord(const EvalOptions& o, const std::vector<std::string>& ids,
                          const std::vector<std::shared_ptr<EvalRecord>>& done, int skipped,
                          double wall, double network_seconds) {
  const auto [begin, end] = o.shard.Range(ids.size());
  std::string out =
      Concat(kEvalShardFormat, "\nshard ", o.shard.index, " ", o.shard.count, "\nrange ", begin,
             " ", end, " ", ids.size(), "\ndigest ", OptionsDigest(o, ids), "\nskipped ", skipped,
             "\nseconds ", Exact(wall), " ", Exact(network_seconds), "\nmodel ", o.model.string(),
             "\ndataset ", o.dataset.string(), "\nsplit ", o.split, "\nnumbers ", o.max_pairs, " ",
             o.bands, " ", o.paint_threshold, " ", o.paint_contrast, " ", o.report_images, " ",
             o.pipeline_tokens, "\npairs ", done.size(), "\n");
  for (const auto& item : done) {
    out += Concat(item->id, " values ", item->values.size());
    for (const auto& [key, v] : item->values) out += Concat(" ", key, " ", Exact(v));
    out += Concat(" bands ", item->band_values.size());
    for (const auto& [key, values] : item->band_values) {
      out += Concat(" ", key, " ", values.size());
      for (double v : values) out += " " + Exact(v);
    }
    out += Concat(" marks ", item->marks.size());
    for (const auto& kind : item->marks) {
      out += Concat(" ", kind.size());
      for (const MarkingCounts& c : kind) out += Concat(" ", c.tp, " ", c.fp, " ", c.fn);
    }
    out += "\n";
  }
  out += "end\n";
  CreateDirectories(o.out / kShardsDir);
  WriteFileAtomic(o.out / ShardRecordName(o.shard), out);
}

struct EvalShardRecord {
  EvalOptions options;
  int64_t begin = 0, end = 0, total = 0, skipped = 0;
  std::string digest;
  double wall = 0, network = 0;
  std::vector<std::shared_ptr<EvalRecord>> items;
};

EvalShardRecord ParseEvalShardRecord(const std::string& text, const std::string& source) {
  const std::vector<std::string> lines = SplitString(text, '\n');
  size_t at = 0;
  auto next = [&]() -> const std::string& {
    if (at >= lines.size())
      throw InputError(source, static_cast<int64_t>(at), "record is cut short");
    return lines[at++];
  };
  auto value = [&](const std::string& key) {
    const std::string& line = next();
    if (line.compare(0, key.size() + 1, key + " ") != 0) {
      throw InputError(source, static_cast<int64_t>(at), Concat("expected '", key, "'"));
    }
    return line.substr(key.size() + 1);
  };
  auto ints = [&](const std::string& key, size_t n) {
    const std::vector<std::string> f = SplitString(value(key), ' ');
    std::vector<int64_t> v(n);
    if (f.size() != n) throw InputError(source, static_cast<int64_t>(at), "wrong field count");
    for (size_t i = 0; i < n; ++i) {
      if (!ParseInt64(f[i], &v[i]))
        throw InputError(source, static_cast<int64_t>(at), "bad number");
    }
    return v;
  };
  EvalShardRecord r;
  if (next() != kEvalShardFormat) throw InputError(source, 1, "not an eval shard record");
  auto v = ints("shard", 2);
  r.options.shard = ShardSpec{static_cast<int>(v[0]), static_cast<int>(v[1])};
  v = ints("range", 3);
  r.begin = v[0], r.end = v[1], r.total = v[2];
  r.digest = value("digest");
  r.skipped = ints("skipped", 1)[0];
  {
    const std::vector<std::string> f = SplitString(value("seconds"), ' ');
    if (f.size() != 2) throw InputError(source, static_cast<int64_t>(at), "bad seconds");
    r.wall = ParseExact(f[0], source);
    r.network = ParseExact(f[1], source);
  }
  r.options.model = value("model");
  r.options.dataset = value("dataset");
  r.options.split = value("split");
  v = ints("numbers", 6);
  r.options.max_pairs = static_cast<int>(v[0]);
  r.options.bands = static_cast<int>(v[1]);
  r.options.paint_threshold = static_cast<int>(v[2]);
  r.options.paint_contrast = static_cast<int>(v[3]);
  r.options.report_images = static_cast<int>(v[4]);
  r.options.pipeline_tokens = static_cast<int>(v[5]);
  const int64_t pairs = ints("pairs", 1)[0];
  for (int64_t p = 0; p < pairs; ++p) {
    const std::vector<std::string> f = SplitString(next(), ' ');
    size_t i = 0;
    auto field = [&]() -> const std::string& {
      if (i >= f.size()) throw InputError(source, static_cast<int64_t>(at), "pair line cut short");
      return f[i++];
    };
    auto count = [&]() {
      int64_t n = 0;
      if (!ParseInt64(field(), &n) || n < 0 || n > 100000) {
        throw InputError(source, static_cast<int64_t>(at), "bad count");
      }
      return n;
    };
    auto item = std::make_shared<EvalRecord>();
    item->id = field();
    if (field() != "values") throw InputError(source, static_cast<int64_t>(at), "expected values");
    for (int64_t n = count(), k = 0; k < n; ++k) {
      const std::string key = field();
      item->values[key] = ParseExact(field(), source);
    }
    if (field() != "bands") throw InputError(source, static_cast<int64_t>(at), "expected bands");
    for (int64_t n = count(), k = 0; k < n; ++k) {
      const std::string key = field();
      std::vector<double>& values = item->band_values[key];
      for (int64_t m = count(), b = 0; b < m; ++b) values.push_back(ParseExact(field(), source));
    }
    if (field() != "marks") throw InputError(source, static_cast<int64_t>(at), "expected marks");
    for (int64_t n = count(), k = 0; k < n; ++k) {
      std::vector<MarkingCounts>& kind = item->marks.emplace_back();
      for (int64_t m = count(), b = 0; b < m; ++b) {
        MarkingCounts c;
        if (!ParseInt64(field(), &c.tp) || !ParseInt64(field(), &c.fp) ||
            !ParseInt64(field(), &c.fn)) {
          throw InputError(source, static_cast<int64_t>(at), "bad marking counts");
        }
        kind.push_back(c);
      }
    }
    if (i != f.size()) throw InputError(source, static_cast<int64_t>(at), "trailing fields");
    r.items.push_back(item);
  }
  if (next() != "end") throw InputError(source, static_cast<int64_t>(at), "expected 'end'");
  r.options.shard = ShardSpec();
  return r;
}

}  // namespace

EvalSummary RunEval(const EvalOptions& options) {
  options.Validate();
  // OpenCV DNN has its own thread pool; hold it to the same --threads limit.
  cv::setNumThreads(GetThreadCount());
  const GeneratorDatasetSpec spec = ReadGeneratorDatasetSpec(options.dataset / "dataset.yaml");
  BevGenerator generator = BevGenerator::Load(options.model);
  generator.ValidateAgainst(spec);
  const fs::path split_a = options.dataset / (options.split + "_A");
  if (!fs::is_directory(split_a)) throw Error(Concat(split_a.string(), ": no such directory"));
  std::vector<std::string> ids;
  for (const auto& entry : fs::directory_iterator(split_a)) {
    if (entry.path().extension() == ".png") ids.push_back(entry.path().stem().string());
  }
  std::sort(ids.begin(), ids.end());
  if (options.max_pairs > 0 && static_cast<int>(ids.size()) > options.max_pairs) {
    ids.resize(options.max_pairs);
  }
  BIPM_CHECK(!ids.empty(), split_a.string(), ": no PNG images");
  // Not a structured binding: lambdas below use them (clang 14, C++17).
  const std::pair<size_t, size_t> block = options.shard.Range(ids.size());
  const size_t block_begin = block.first, block_end = block.second;
  const fs::path gt_dir = options.dataset / (options.split + "_gt");
  const fs::path gtmark_dir = options.dataset / (options.split + "_gtmark");
  const bool has_gt = fs::is_directory(gt_dir);
  const bool has_gtmark = has_gt && fs::is_directory(gtmark_dir);
  CreateDirectories(options.out / "pairs");
  CreateDirectories(options.out / "generated");
  MetricSettings settings;
  settings.bands = MakeEvalBands(spec.bev_rows, options.bands);
  settings.paint_threshold = options.paint_threshold;
  settings.paint_contrast = options.paint_contrast;
  settings.has_gt = has_gt;
  settings.has_gtmark = has_gtmark;
  auto sub = [&](const std::string& what, const std::string& id) {
    return options.dataset / (options.split + "_" + what) / (id + ".png");
  };

  std::vector<std::shared_ptr<EvalRecord>> done;
  // Items are owned here and passed through the pipeline as raw pointers: a
  // pipeline cancelled by an exception (a failed write, say) does not destroy
  // the tokens in flight, so shared_ptr tokens would leak their items.
  std::vector<std::shared_ptr<Item>> owned;
  double network_seconds = 0;
  int skipped = 0;
  size_t next = block_begin;
  ProgressBar progress("eval", static_cast<int64_t>(block_end - block_begin));
  const Clock::time_point start = Clock::now();
  tbb::parallel_pipeline(
      static_cast<size_t>(options.pipeline_tokens),
      tbb::make_filter<
          void, Item*>(tbb::filter_mode::serial_in_order, [&](tbb::flow_control& fc) -> Item* {
        if (next >= block_end) {
          fc.stop();
          return nullptr;
        }
        owned.push_back(std::make_shared<Item>());
        Item* item = owned.back().get();
        item->index = static_cast<int>(next);
        item->id = ids[next++];
        try {
          const std::string& id = item->id;
          item->images.front =
              ReadImage(sub("A", id), cv::IMREAD_COLOR, spec.front_height, spec.front_width);
          item->images.ipm =
              ReadImage(sub("ipm", id), cv::IMREAD_COLOR, spec.bev_rows, spec.bev_cols);
          item->images.label =
              ReadImage(sub("B", id), cv::IMREAD_COLOR, spec.bev_rows, spec.bev_cols);
          item->images.mask =
              ReadImage(sub("mask", id), cv::IMREAD_GRAYSCALE, spec.bev_rows, spec.bev_cols) >= 128;
          if (has_gt) {
            item->images.gt =
                ReadImage(sub("gt", id), cv::IMREAD_COLOR, spec.bev_rows, spec.bev_cols);
          }
          if (has_gtmark) {
            item->images.gtmark = ReadImage(sub("gtmark", id), cv::IMREAD_GRAYSCALE, spec.bev_rows,
                                            spec.bev_cols) >= 128;
          }
        } catch (const Error& e) {
          item->skip = true;
          item->error = e.what();
        }
        return item;
      }) & tbb::make_filter<Item*, Item*>(tbb::filter_mode::serial_in_order, [&](Item* item) {
        if (item->skip) return item;
        const Clock::time_point t0 = Clock::now();
        item->images.generated = generator.Run(item->images.front);
        network_seconds += Seconds(t0, Clock::now());
        return item;
      }) & tbb::make_filter<Item*, Item*>(tbb::filter_mode::parallel, [&](Item* item) {
        if (item->skip) return item;
        MeasurePair(item->images, settings, item);
        // Paired image: front (scaled to the BEV height) | IPM | generated | label [| GT].
        cv::Mat front_scaled;
        const int fw = std::max(
            1, static_cast<int>(std::lround(item->images.front.cols * double(spec.bev_rows) /
                                            item->images.front.rows)));
        cv::resize(item->images.front, front_scaled, cv::Size(fw, spec.bev_rows), 0, 0,
                   cv::INTER_AREA);
        std::vector<cv::Mat> parts = {front_scaled, item->images.ipm, item->images.generated,
                                      item->images.label};
        if (has_gt) parts.push_back(item->images.gt);
        std::vector<cv::Mat> spaced;
        const cv::Mat gap(spec.bev_rows, 2, CV_8UC3, cv::Scalar(255, 255, 255));
        for (size_t i = 0; i < parts.size(); ++i) {
          if (i) spaced.push_back(gap);
          spaced.push_back(parts[i]);
        }
        cv::Mat paired;
        cv::hconcat(spaced, paired);
        cv::imencode(".png", paired, item->paired_png);
        return item;
      }) & tbb::make_filter<Item*, void>(tbb::filter_mode::serial_in_order, [&](Item* item) {
        progress.Advance();
        if (item->skip) {
          LogWarning("eval: skipping pair ", item->id, ": ", item->error);
          ++skipped;
          return;
        }
        std::vector<uint8_t> generated_png;
        cv::imencode(".png", item->images.generated, generated_png);
        WriteFileAtomic(options.out / "generated" / (item->id + ".png"), generated_png.data(),
                        generated_png.size());
        WriteFileAtomic(options.out / "pairs" / (item->id + ".png"), item->paired_png.data(),
                        item->paired_png.size());
        item->images = EvalImages();  // keep only what the report needs
        if (static_cast<int>(done.size()) >= options.report_images || options.shard.enabled()) {
          item->paired_png.clear();
        }
        done.push_back(owned[static_cast<size_t>(item->index) - block_begin]);
      }));
  progress.Finish();
  const double wall = Seconds(start, Clock::now());
  if (options.shard.enabled()) {
    WriteEvalShardRecord(options, ids, done, skipped, wall, network_seconds);
    EvalSummary summary;
    summary.pairs = static_cast<int>(done.size());
    summary.has_gt = has_gt;
    summary.wall_seconds = wall;
    summary.network_seconds = network_seconds;
    return summary;
  }
  BIPM_CHECK(!done.empty(), "eval: every pair of ", split_a.string(), " failed");
  EvalRunFacts facts;
  facts.skipped = skipped;
  facts.has_gt = has_gt;
  facts.has_gtmark = has_gtmark;
  facts.wall_seconds = wall;
  facts.network_seconds = network_seconds;
  return WriteEvalResults(options, spec, done, facts);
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
  int skipped = 0;
  double wall = 0, network = 0;
  for (int k = 0; k < n; ++k) {
    if (!records[k]) {
      result.resubmit.push_back(k);
      continue;
    }
    EvalShardRecord& r = *records[k];
    const auto [begin, end] = ShardSpec{k, n}.Range(static_cast<size_t>(r.total));
    std::string problem;
    if (r.digest != digest) {
      problem = "made from other inputs or options";
    } else if (r.begin != static_cast<int64_t>(begin) || r.end != static_cast<int64_t>(end)) {
      problem = "record names another block of the pairs";
    } else {
      for (const auto& item : r.items) {
        if (!fs::is_regular_file(out / "pairs" / (item->id + ".png")) ||
            !fs::is_regular_file(out / "generated" / (item->id + ".png"))) {
          problem = Concat("images of pair ", item->id, " missing");
          break;
        }
      }
    }
    if (!problem.empty()) {
      result.problems.push_back(Concat("shard ", k, "/", n, ": ", problem));
      result.resubmit.push_back(k);
      continue;
    }
    result.items = r.total;
    skipped += static_cast<int>(r.skipped);
    wall += r.wall;
    network += r.network;
    done.insert(done.end(), r.items.begin(), r.items.end());
  }
  if (!result.resubmit.empty()) return result;
  if (done.empty()) {
    result.problems.push_back("every pair failed in every shard");
    return result;
  }
  result.complete = true;
  if (check_only) return result;
  EvalOptions options = records[0]->options;
  options.out = out;
  const GeneratorDatasetSpec spec = ReadGeneratorDatasetSpec(options.dataset / "dataset.yaml");
  const bool has_gt = fs::is_directory(options.dataset / (options.split + "_gt"));
  const bool has_gtmark = has_gt && fs::is_directory(options.dataset / (options.split + "_gtmark"));
  // The report shows the first pairs: their paired images are on disk.
  for (int i = 0; i < static_cast<int>(done.size()) && i < options.report_images; ++i) {
    done[i]->paired_png = ReadFileBytes(out / "pairs" / (done[i]->id + ".png"));
  }
  std::error_code ec;
  fs::remove_all(out / kShardsDir, ec);
  EvalRunFacts facts;
  facts.skipped = skipped;
  facts.has_gt = has_gt;
  facts.has_gtmark = has_gtmark;
  facts.wall_seconds = wall;
  facts.network_seconds = network;
  WriteEvalResults(options, spec, done, facts);
  return result;
}

}  // namespace bipm
