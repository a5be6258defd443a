#include "pipeline/eval_results.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <string>

#include "core/files.h"
#include "core/log.h"
#include "pipeline/eval_report.h"

namespace bipm {
namespace {

// Numbers of the CSV and JSON files: 8 significant digits, "null" for NaN
// and inf (valid JSON; an empty-mask figure is not a number).
std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream s;
  s << std::setprecision(8) << v;
  return s.str();
}

// metrics.csv: one row per pair, its values then its per-band values.
void WriteMetricsCsv(const std::filesystem::path& path,
                     const std::vector<std::shared_ptr<EvalRecord>>& records, int nb) {
  const EvalRecord& first = *records.front();
  std::ostringstream csv;
  csv << "id";
  for (const auto& [key, value] : first.values) csv << "," << key;
  for (const auto& [key, values] : first.band_values) {
    for (int b = 0; b < nb; ++b) csv << "," << key << ".band" << b;
  }
  csv << "\n";
  for (const auto& record : records) {
    csv << record->id;
    for (const auto& [key, value] : first.values) csv << "," << Num(record->values.at(key));
    for (const auto& [key, values] : record->band_values) {
      for (double v : values) csv << "," << Num(v);
    }
    csv << "\n";
  }
  WriteFileAtomic(path, csv.str());
}

// bands.csv: one row per band, its distance range and per-band means.
void WriteBandsCsv(const std::filesystem::path& path, const EvalSummary& summary, int nb) {
  std::ostringstream csv;
  csv << "band,near_m,far_m";
  for (const auto& [key, values] : summary.per_band) csv << "," << key;
  csv << "\n";
  for (int b = 0; b < nb; ++b) {
    csv << b << "," << Num(summary.band_near_m[b]) << "," << Num(summary.band_far_m[b]);
    for (const auto& [key, values] : summary.per_band) csv << "," << Num(values[b]);
    csv << "\n";
  }
  WriteFileAtomic(path, csv.str());
}

// A JSON list of the first nb numbers.
std::string JsonList(const std::vector<double>& values, int nb) {
  std::ostringstream j;
  j << "[";
  for (int b = 0; b < nb; ++b) j << (b ? ", " : "") << Num(values[b]);
  j << "]";
  return j.str();
}

// summary.json: options, counts, timing, aggregates, bands.
void WriteSummaryJson(const std::filesystem::path& path, const EvalOptions& options,
                      const EvalSummary& summary, const EvalRunFacts& facts) {
  const int nb = options.bands;
  std::ostringstream j;
  j << "{\n  \"options\": " << FieldsToJson(options) << ",\n";
  j << "  \"pairs\": " << summary.pairs << ",\n  \"skipped\": " << facts.skipped
    << ",\n  \"has_gt\": " << (facts.has_gt ? "true" : "false")
    << ",\n  \"has_gt_markings\": " << (facts.has_gtmark ? "true" : "false") << ",\n";
  j << "  \"timing\": {\"wall_seconds\": " << Num(facts.wall_seconds)
    << ", \"network_seconds\": " << Num(facts.network_seconds)
    << ", \"images_per_second\": " << Num(summary.images_per_second)
    << ", \"share_outside_network\": " << Num(summary.share_outside_network) << "},\n";
  j << "  \"aggregate\": {";
  bool first = true;
  for (const auto& [key, value] : summary.aggregate) {
    j << (first ? "" : ", ") << "\n    \"" << key << "\": " << Num(value);
    first = false;
  }
  j << "\n  },\n  \"bands\": {\n    \"near_m\": " << JsonList(summary.band_near_m, nb)
    << ",\n    \"far_m\": " << JsonList(summary.band_far_m, nb);
  for (const auto& [key, values] : summary.per_band) {
    j << ",\n    \"" << key << "\": " << JsonList(values, nb);
  }
  j << "\n  }\n}\n";
  WriteFileAtomic(path, j.str());
}

}  // namespace

EvalSummary WriteEvalResults(const EvalOptions& options, const GeneratorDatasetSpec& spec,
                             const std::vector<std::shared_ptr<EvalRecord>>& records,
                             const EvalRunFacts& facts) {
  EvalSummary summary =
      AggregateEvalRecords(records, spec, options.bands, facts.has_gt, facts.has_gtmark);
  const double wall = facts.wall_seconds;
  summary.wall_seconds = wall;
  summary.network_seconds = facts.network_seconds;
  summary.images_per_second = wall > 0 ? records.size() / wall : 0;
  summary.share_outside_network = wall > 0 ? std::max(0.0, 1.0 - facts.network_seconds / wall) : 0;

  WriteMetricsCsv(options.out / "metrics.csv", records, options.bands);
  WriteBandsCsv(options.out / "bands.csv", summary, options.bands);
  WriteSummaryJson(options.out / "summary.json", options, summary, facts);
  summary.report_html = options.out / "report.html";
  WriteEvalReport(summary.report_html, options, summary, records, facts.skipped, facts.has_gtmark);
  LogInfo("eval: ", summary.pairs, " pairs, ", summary.images_per_second, " images/s, ",
          100 * summary.share_outside_network, "% outside the network; report ",
          summary.report_html.string());
  return summary;
}

}  // namespace bipm
