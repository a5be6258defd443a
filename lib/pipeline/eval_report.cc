#include "pipeline/eval_report.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <sstream>
#include <string>

#include "core/error.h"
#include "core/files.h"

namespace bipm {
namespace {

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

// Numbers for people: 4 decimals, 1 from 100 on, a dash for NaN.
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

using Series = std::map<std::string, std::vector<double>>;

// The layout of a line chart (pixels) and its value range: maps band index
// and value to SVG coordinates.
struct ChartFrame {
  static constexpr int width = 420, height = 240, left = 60, right = 110, top = 28, bottom = 40;
  static constexpr double plot_w = width - left - right, plot_h = height - top - bottom;
  double lo = 0, hi = 0;
  size_t n = 0;  // bands along x

  double px(size_t i) const { return left + (n > 1 ? plot_w * i / (n - 1) : plot_w / 2); }
  double py(double v) const { return top + plot_h * (1 - (v - lo) / (hi - lo)); }
};

// The range of the finite values, including 0 (a unit range when empty or flat).
ChartFrame MakeChartFrame(const Series& series, size_t n) {
  ChartFrame f;
  f.n = n;
  bool any = false;
  for (const auto& [name, values] : series) {
    for (double v : values) {
      if (!std::isfinite(v)) continue;
      f.hi = any ? std::max(f.hi, v) : v;
      f.lo = any ? std::min(f.lo, v) : std::min(0.0, v);
      any = true;
    }
  }
  if (!any || f.hi <= f.lo) f.hi = f.lo + 1;
  return f;
}

// Title, plot box, value ticks and band labels.
void ChartAxes(const ChartFrame& f, const std::string& title,
               const std::vector<std::string>& x_labels, std::ostringstream& s) {
  const int left = ChartFrame::left, top = ChartFrame::top, height = ChartFrame::height,
            bottom = ChartFrame::bottom;
  const double plot_w = ChartFrame::plot_w, plot_h = ChartFrame::plot_h;
  s << "<svg xmlns='http://www.w3.org/2000/svg' width='" << ChartFrame::width << "' height='"
    << height << "' class='chart'><text x='" << left << "' y='16' font-size='13'>"
    << EscapeHtml(title) << "</text><rect x='" << left << "' y='" << top << "' width='" << plot_w
    << "' height='" << plot_h << "' fill='none' stroke='#888'/>";
  for (int t = 0; t <= 4; ++t) {
    const double v = f.lo + (f.hi - f.lo) * t / 4;
    s << "<text x='" << left - 4 << "' y='" << f.py(v) + 4 << "' font-size='10' text-anchor='end'>"
      << HtmlNum(v) << "</text>";
  }
  for (size_t i = 0; i < f.n; ++i) {
    s << "<text x='" << f.px(i) << "' y='" << height - bottom + 14
      << "' font-size='10' text-anchor='middle'>" << EscapeHtml(x_labels[i]) << "</text>";
  }
  s << "<text x='" << left + plot_w / 2 << "' y='" << height - 6
    << "' font-size='11' text-anchor='middle'>distance band (m)</text>";
}

// Series k: its polyline and points over the finite values, and its legend entry.
void ChartLine(const ChartFrame& f, int k, const std::string& name,
               const std::vector<double>& values, std::ostringstream& s) {
  static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"};
  const char* colour = colours[k % 5];
  std::ostringstream points;
  for (size_t i = 0; i < values.size() && i < f.n; ++i) {
    if (std::isfinite(values[i])) points << f.px(i) << "," << f.py(values[i]) << " ";
  }
  s << "<polyline fill='none' stroke='" << colour << "' stroke-width='2' points='" << points.str()
    << "'/>";
  for (size_t i = 0; i < values.size() && i < f.n; ++i) {
    if (std::isfinite(values[i])) {
      s << "<circle cx='" << f.px(i) << "' cy='" << f.py(values[i]) << "' r='3' fill='" << colour
        << "'/>";
    }
  }
  s << "<text x='" << ChartFrame::width - ChartFrame::right + 8 << "' y='"
    << ChartFrame::top + 14 + 16 * k << "' font-size='11' fill='" << colour << "'>"
    << EscapeHtml(name) << "</text>";
}

// A small inline SVG line chart of per-band series.
std::string LineChart(const std::string& title, const std::vector<std::string>& x_labels,
                      const Series& series) {
  const ChartFrame frame = MakeChartFrame(series, x_labels.size());
  std::ostringstream s;
  ChartAxes(frame, title, x_labels, s);
  int k = 0;
  for (const auto& [name, values] : series) ChartLine(frame, k++, name, values, s);
  s << "</svg>";
  return s.str();
}

// "near-far" in metres, one decimal, per band.
std::vector<std::string> BandLabels(const EvalSummary& summary, int nb) {
  std::vector<std::string> labels;
  for (int b = 0; b < nb; ++b) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(1) << summary.band_near_m[b] << "-"
      << summary.band_far_m[b];
    labels.push_back(s.str());
  }
  return labels;
}

// The per-band figure "<kind>.<suffix>" of every kind that has it.
Series KindSeries(const EvalSummary& summary, const std::string& suffix) {
  Series out;
  for (const char* kind : kEvalKinds) {
    const auto it = summary.per_band.find(Concat(kind, ".", suffix));
    if (it != summary.per_band.end()) out[kind] = it->second;
  }
  return out;
}

// Page head, title and the one-line account of the run.
void ReportIntro(const EvalOptions& options, const EvalSummary& summary, int skipped,
                 std::ostringstream& h) {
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
}

void AggregateTable(const EvalSummary& summary, std::ostringstream& h) {
  h << "<h2>Aggregate (mean over pairs)</h2>\n<table><tr><th>metric</th><th>value</th></tr>\n";
  for (const auto& [key, value] : summary.aggregate) {
    h << "<tr><td style='text-align:left'>" << EscapeHtml(key) << "</td><td>" << HtmlNum(value)
      << "</td></tr>\n";
  }
  h << "</table>\n";
}

// Charts of sharpness (and marking rates with GT markings), then the table
// of every per-band figure.
void BandSection(const EvalSummary& summary, int nb, bool has_gtmark, std::ostringstream& h) {
  const std::vector<std::string> labels = BandLabels(summary, nb);
  h << "<h2>By distance band</h2>\n<div>";
  h << LineChart("Sharpness (mean gradient energy)", labels, KindSeries(summary, "sharpness"));
  if (summary.has_gt) {
    h << LineChart("PSNR vs GT (dB, label mask)", labels, KindSeries(summary, "psnr"));
  }
  if (has_gtmark) {
    h << LineChart("Marking recall vs GT", labels, KindSeries(summary, "marking_recall"));
    h << LineChart("Marking precision vs GT", labels, KindSeries(summary, "marking_precision"));
  }
  h << "</div>\n<table><tr><th>band</th><th>distance (m)</th>";
  for (const auto& [key, values] : summary.per_band) h << "<th>" << EscapeHtml(key) << "</th>";
  h << "</tr>\n";
  for (int b = 0; b < nb; ++b) {
    h << "<tr><td>" << b << "</td><td>" << labels[b] << "</td>";
    for (const auto& [key, values] : summary.per_band) h << "<td>" << HtmlNum(values[b]) << "</td>";
    h << "</tr>\n";
  }
  h << "</table>\n";
}

// The paired images kept for the report, inline.
void PairSection(const std::vector<std::shared_ptr<EvalRecord>>& records, bool has_gt,
                 std::ostringstream& h) {
  h << "<h2>Pairs</h2>\n<p>front | homography IPM | generated | stitched label"
    << (has_gt ? " | ground truth" : "") << "</p>\n";
  for (const auto& record : records) {
    if (record->paired_png.empty()) continue;
    h << "<div class='pair'><div>" << EscapeHtml(record->id) << "</div><img alt='"
      << EscapeHtml(record->id) << "' src='data:image/png;base64," << Base64(record->paired_png)
      << "'></div>\n";
  }
}

}  // namespace

void WriteEvalReport(const std::filesystem::path& path, const EvalOptions& options,
                     const EvalSummary& summary,
                     const std::vector<std::shared_ptr<EvalRecord>>& records, int skipped,
                     bool has_gtmark) {
  std::ostringstream h;
  ReportIntro(options, summary, skipped, h);
  AggregateTable(summary, h);
  BandSection(summary, options.bands, has_gtmark, h);
  PairSection(records, summary.has_gt, h);
  // For headless checks: marks the body with the number of broken images.
  h << "<script>window.addEventListener('load',function(){var n=0;"
       "document.querySelectorAll('img').forEach(function(i){if(!i.complete||"
       "i.naturalWidth===0)n++;});document.body.setAttribute('data-broken-images',n);"
       "document.body.setAttribute('data-images',document.images.length);});</script>\n";
  h << "</body></html>\n";
  WriteFileAtomic(path, h.str());
}

}  // namespace bipm
