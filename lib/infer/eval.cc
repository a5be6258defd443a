#include "infer/eval.h"

#include <tbb/parallel_pipeline.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "infer/eval_metrics.h"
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

std::string Base64(const std::vector<uint8_t>& data) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((data.size() + 2) / 3 * 4);
  for (size_t i = 0; i < data.size(); i += 3) {
    const uint32_t b0 = data[i], b1 = i + 1 < data.size() ? data[i + 1] : 0,
                   b2 = i + 2 < data.size() ? data[i + 2] : 0;
    const uint32_t v = (b0 << 16) | (b1 << 8) | b2;
    out += table[(v >> 18) & 63];
    out += table[(v >> 12) & 63];
    out += i + 1 < data.size() ? table[(v >> 6) & 63] : '=';
    out += i + 2 < data.size() ? table[v & 63] : '=';
  }
  return out;
}

std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream s;
  s << std::setprecision(8) << v;
  return s.str();
}

std::string HtmlNum(double v) {
  if (!std::isfinite(v)) return "&ndash;";
  std::ostringstream s;
  s << std::fixed << std::setprecision(std::fabs(v) >= 100 ? 1 : 4) << v;
  return s.str();
}

std::string EscapeHtml(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// A small inline SVG line chart of per-band series.
std::string LineChart(const std::string& title, const std::vector<std::string>& x_labels,
                      const std::map<std::string, std::vector<double>>& series) {
  const int width = 420, height = 240, left = 60, right = 110, top = 28, bottom = 40;
  double lo = 0, hi = 0;
  bool any = false;
  for (const auto& [name, values] : series) {
    for (double v : values) {
      if (!std::isfinite(v)) continue;
      hi = any ? std::max(hi, v) : v;
      lo = any ? std::min(lo, v) : std::min(0.0, v);
      any = true;
    }
  }
  if (!any || hi <= lo) hi = lo + 1;
  const double plot_w = width - left - right, plot_h = height - top - bottom;
  const size_t n = x_labels.size();
  auto px = [&](size_t i) { return left + (n > 1 ? plot_w * i / (n - 1) : plot_w / 2); };
  auto py = [&](double v) { return top + plot_h * (1 - (v - lo) / (hi - lo)); };
  static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"};
  std::ostringstream s;
  s << "<svg xmlns='http://www.w3.org/2000/svg' width='" << width << "' height='" << height
    << "' class='chart'><text x='" << left << "' y='16' font-size='13'>" << EscapeHtml(title)
    << "</text><rect x='" << left << "' y='" << top << "' width='" << plot_w << "' height='"
    << plot_h << "' fill='none' stroke='#888'/>";
  for (int t = 0; t <= 4; ++t) {
    const double v = lo + (hi - lo) * t / 4;
    s << "<text x='" << left - 4 << "' y='" << py(v) + 4 << "' font-size='10' text-anchor='end'>"
      << HtmlNum(v) << "</text>";
  }
  for (size_t i = 0; i < n; ++i) {
    s << "<text x='" << px(i) << "' y='" << height - bottom + 14
      << "' font-size='10' text-anchor='middle'>" << EscapeHtml(x_labels[i]) << "</text>";
  }
  s << "<text x='" << left + plot_w / 2 << "' y='" << height - 6
    << "' font-size='11' text-anchor='middle'>distance band (m)</text>";
  int k = 0;
  for (const auto& [name, values] : series) {
    const char* colour = colours[k % 5];
    std::ostringstream points;
    for (size_t i = 0; i < values.size() && i < n; ++i) {
      if (std::isfinite(values[i])) points << px(i) << "," << py(values[i]) << " ";
    }
    s << "<polyline fill='none' stroke='" << colour << "' stroke-width='2' points='" << points.str()
      << "'/>";
    for (size_t i = 0; i < values.size() && i < n; ++i) {
      if (std::isfinite(values[i])) {
        s << "<circle cx='" << px(i) << "' cy='" << py(values[i]) << "' r='3' fill='" << colour
          << "'/>";
      }
    }
    s << "<text x='" << width - right + 8 << "' y='" << top + 14 + 16 * k
      << "' font-size='11' fill='" << colour << "'>" << EscapeHtml(name) << "</text>";
    ++k;
  }
  s << "</svg>";
  return s.str();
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

// metrics.csv, bands.csv, summary.json and report.html from the evaluated
// pairs, in order: the end of an unsharded run and of a merge of eval shards.
EvalSummary WriteEvalResults(const EvalOptions& options, const GeneratorDatasetSpec& spec,
                             const std::vector<std::shared_ptr<EvalRecord>>& done, int skipped,
                             bool has_gt, bool has_gtmark, double wall, double network_seconds) {
  const int nb = options.bands;
  EvalSummary summary = AggregateEvalRecords(done, spec, nb, has_gt, has_gtmark);
  summary.wall_seconds = wall;
  summary.network_seconds = network_seconds;
  summary.images_per_second = wall > 0 ? done.size() / wall : 0;
  summary.share_outside_network = wall > 0 ? std::max(0.0, 1.0 - network_seconds / wall) : 0;
  std::vector<std::string> keys;
  for (const auto& [key, value] : done.front()->values) keys.push_back(key);

  // metrics.csv: one row per pair.
  {
    std::ostringstream csv;
    csv << "id";
    for (const std::string& key : keys) csv << "," << key;
    for (const auto& [key, values] : done.front()->band_values) {
      for (int b = 0; b < nb; ++b) csv << "," << key << ".band" << b;
    }
    csv << "\n";
    for (const auto& item : done) {
      csv << item->id;
      for (const std::string& key : keys) csv << "," << Num(item->values.at(key));
      for (const auto& [key, values] : item->band_values) {
        for (double v : values) csv << "," << Num(v);
      }
      csv << "\n";
    }
    WriteFileAtomic(options.out / "metrics.csv", csv.str());
  }
  // bands.csv: one row per band.
  {
    std::ostringstream csv;
    csv << "band,near_m,far_m";
    for (const auto& [key, values] : summary.per_band) csv << "," << key;
    csv << "\n";
    for (int b = 0; b < nb; ++b) {
      csv << b << "," << Num(summary.band_near_m[b]) << "," << Num(summary.band_far_m[b]);
      for (const auto& [key, values] : summary.per_band) csv << "," << Num(values[b]);
      csv << "\n";
    }
    WriteFileAtomic(options.out / "bands.csv", csv.str());
  }
  // summary.json: options, aggregates, bands, timing.
  {
    std::ostringstream j;
    j << "{\n  \"options\": {\"model\": \"" << options.model.string() << "\", \"dataset\": \""
      << options.dataset.string() << "\", \"split\": \"" << options.split
      << "\", \"max_pairs\": " << options.max_pairs << ", \"bands\": " << options.bands
      << ", \"paint_threshold\": " << options.paint_threshold
      << ", \"paint_contrast\": " << options.paint_contrast
      << ", \"report_images\": " << options.report_images
      << ", \"pipeline_tokens\": " << options.pipeline_tokens << "},\n";
    j << "  \"pairs\": " << summary.pairs << ",\n  \"skipped\": " << skipped
      << ",\n  \"has_gt\": " << (has_gt ? "true" : "false")
      << ",\n  \"has_gt_markings\": " << (has_gtmark ? "true" : "false") << ",\n";
    j << "  \"timing\": {\"wall_seconds\": " << Num(wall)
      << ", \"network_seconds\": " << Num(network_seconds)
      << ", \"images_per_second\": " << Num(summary.images_per_second)
      << ", \"share_outside_network\": " << Num(summary.share_outside_network) << "},\n";
    j << "  \"aggregate\": {";
    bool first = true;
    for (const auto& [key, value] : summary.aggregate) {
      j << (first ? "" : ", ") << "\n    \"" << key << "\": " << Num(value);
      first = false;
    }
    j << "\n  },\n  \"bands\": {\n    \"near_m\": [";
    for (int b = 0; b < nb; ++b) j << (b ? ", " : "") << Num(summary.band_near_m[b]);
    j << "],\n    \"far_m\": [";
    for (int b = 0; b < nb; ++b) j << (b ? ", " : "") << Num(summary.band_far_m[b]);
    j << "]";
    for (const auto& [key, values] : summary.per_band) {
      j << ",\n    \"" << key << "\": [";
      for (int b = 0; b < nb; ++b) j << (b ? ", " : "") << Num(values[b]);
      j << "]";
    }
    j << "\n  }\n}\n";
    WriteFileAtomic(options.out / "summary.json", j.str());
  }
  // report.html: self-contained (images inline, charts as inline SVG).
  {
    std::vector<std::string> band_labels;
    for (int b = 0; b < nb; ++b) {
      std::ostringstream s;
      s << std::fixed << std::setprecision(1) << summary.band_near_m[b] << "-"
        << summary.band_far_m[b];
      band_labels.push_back(s.str());
    }
    auto series = [&](const std::string& suffix) {
      std::map<std::string, std::vector<double>> out;
      for (const char* kind : kEvalKinds) {
        const auto it = summary.per_band.find(Concat(kind, ".", suffix));
        if (it != summary.per_band.end()) out[kind] = it->second;
      }
      return out;
    };
    std::ostringstream h;
    h << "<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>bipm eval</title><style>"
         "body{font-family:sans-serif;margin:20px}table{border-collapse:collapse}"
         "td,th{border:1px solid #aaa;padding:3px 8px;text-align:right}"
         "th{background:#eee}.pair{margin:6px 0}.pair img{image-rendering:pixelated;"
         "height:192px}</style></head><body>\n";
    h << "<h1>bipm eval: " << EscapeHtml(options.split) << " split</h1>\n<p>Model "
      << EscapeHtml(options.model.string()) << ", dataset " << EscapeHtml(options.dataset.string())
      << ". " << summary.pairs << " pairs (" << skipped << " skipped), "
      << HtmlNum(summary.images_per_second) << " images/s, "
      << HtmlNum(100 * summary.share_outside_network) << "% of the time outside the network.</p>\n";
    h << "<h2>Aggregate (mean over pairs)</h2>\n<table><tr><th>metric</th><th>value</th></tr>\n";
    for (const auto& [key, value] : summary.aggregate) {
      h << "<tr><td style='text-align:left'>" << EscapeHtml(key) << "</td><td>" << HtmlNum(value)
        << "</td></tr>\n";
    }
    h << "</table>\n<h2>By distance band</h2>\n<div>";
    h << LineChart("Sharpness (mean gradient energy)", band_labels, series("sharpness"));
    if (has_gtmark) {
      h << LineChart("Marking recall vs GT", band_labels, series("marking_recall"));
      h << LineChart("Marking precision vs GT", band_labels, series("marking_precision"));
    }
    h << "</div>\n<table><tr><th>band</th><th>distance (m)</th>";
    for (const auto& [key, values] : summary.per_band) h << "<th>" << EscapeHtml(key) << "</th>";
    h << "</tr>\n";
    for (int b = 0; b < nb; ++b) {
      h << "<tr><td>" << b << "</td><td>" << band_labels[b] << "</td>";
      for (const auto& [key, values] : summary.per_band)
        h << "<td>" << HtmlNum(values[b]) << "</td>";
      h << "</tr>\n";
    }
    h << "</table>\n<h2>Pairs</h2>\n<p>front | homography IPM | generated | stitched label"
      << (has_gt ? " | ground truth" : "") << "</p>\n";
    for (const auto& item : done) {
      if (item->paired_png.empty()) continue;
      h << "<div class='pair'><div>" << EscapeHtml(item->id) << "</div><img alt='"
        << EscapeHtml(item->id) << "' src='data:image/png;base64," << Base64(item->paired_png)
        << "'></div>\n";
    }
    // For headless checks: marks the body with the number of broken images.
    h << "<script>window.addEventListener('load',function(){var n=0;"
         "document.querySelectorAll('img').forEach(function(i){if(!i.complete||"
         "i.naturalWidth===0)n++;});document.body.setAttribute('data-broken-images',n);"
         "document.body.setAttribute('data-images',document.images.length);});</script>\n";
    h << "</body></html>\n";
    summary.report_html = options.out / "report.html";
    WriteFileAtomic(summary.report_html, h.str());
  }
  LogInfo("eval: ", summary.pairs, " pairs, ", summary.images_per_second, " images/s, ",
          100 * summary.share_outside_network, "% outside the network; report ",
          summary.report_html.string());
  return summary;
}

}  // namespace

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
  return WriteEvalResults(options, spec, done, skipped, has_gt, has_gtmark, wall, network_seconds);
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
  WriteEvalResults(options, spec, done, skipped, has_gt, has_gtmark, wall, network);
  return result;
}

}  // namespace bipm
