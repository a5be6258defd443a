#include "dataset/pairs_manifest.h"

#include <yaml-cpp/yaml.h>

#include <cstdio>

#include "core/error.h"
#include "core/files.h"

namespace bipm {
namespace {

std::string Number(double value, int digits) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", digits, value);
  return buffer;
}

std::string Quote(const std::string& text) { return "\"" + JsonEscape(text) + "\""; }

}  // namespace

std::string JsonEscape(const std::string& text) {
  std::string out;
  for (unsigned char c : text) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (c < 0x20) {
          char buffer[8];
          std::snprintf(buffer, sizeof(buffer), "\\u%04x", c);
          out += buffer;
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out;
}

std::string FormatRecordJson(const PairRecord& r) {
  std::string files;
  for (const auto& file : r.files) files += (files.empty() ? "" : ",") + Quote(file);
  return Concat(
      "{\"id\":", Quote(r.id), ",\"traversal\":", Quote(r.traversal),
      ",\"timestamp\":", r.timestamp, ",\"frame_index\":", r.frame_index,
      ",\"split\":", Quote(r.split), ",\"status\":", Quote(r.status),
      ",\"reason\":", Quote(r.reason), ",\"frames_considered\":", r.frames_considered,
      ",\"frames_used\":", r.frames_used, ",\"frames_missing\":", r.frames_missing,
      ",\"coverage\":", Number(r.coverage, 6), ",\"mean_density\":", Number(r.mean_density, 6),
      ",\"poses\":", Quote(r.poses), ",\"refine_views\":", r.refine_views,
      ",\"refine_fallbacks\":", r.refine_fallbacks, ",\"refine_dropped\":", r.refine_dropped,
      ",\"refine_followed\":", r.refine_followed,
      ",\"refine_mean_shift\":", Number(r.refine_mean_shift, 6),
      ",\"refine_max_shift\":", Number(r.refine_max_shift, 6),
      ",\"refine_max_yaw_deg\":", Number(r.refine_max_yaw_deg, 6),
      ",\"refine_final_cost\":", Number(r.refine_final_cost, 9),
      ",\"refine_significance\":", Number(r.refine_significance, 6),
      ",\"refine_kept_vo\":", r.refine_kept_vo ? "true" : "false",
      ",\"source_gap_m\":", Number(r.source_gap_m, 6),
      ",\"source_scale\":", Number(r.source_scale, 6),
      ",\"has_position\":", r.has_position ? "true" : "false",
      ",\"latitude\":", Number(r.latitude, 9), ",\"longitude\":", Number(r.longitude, 9),
      ",\"tile\":", Quote(r.tile), ",\"hash\":", Quote(r.hash), ",\"files\":[", files, "]}");
}

PairRecord ParseRecordJson(const std::string& text, const std::string& source) {
  PairRecord r;
  try {
    const YAML::Node node = YAML::Load(text);
    if (!node.IsMap()) throw InputError(source, 1, "item record is not a JSON object");
    r.id = node["id"].as<std::string>();
    r.traversal = node["traversal"].as<std::string>();
    r.timestamp = node["timestamp"].as<int64_t>();
    r.frame_index = node["frame_index"].as<int64_t>();
    r.split = node["split"].as<std::string>();
    r.status = node["status"].as<std::string>();
    r.reason = node["reason"].as<std::string>();
    r.frames_considered = node["frames_considered"].as<int>();
    r.frames_used = node["frames_used"].as<int>();
    r.frames_missing = node["frames_missing"].as<int>();
    r.coverage = node["coverage"].as<double>();
    r.mean_density = node["mean_density"].as<double>();
    // Records written before pose refinement existed have none of these.
    if (node["poses"]) {
      r.poses = node["poses"].as<std::string>();
      r.refine_views = node["refine_views"].as<int>();
      r.refine_fallbacks = node["refine_fallbacks"].as<int>();
      if (node["refine_dropped"]) r.refine_dropped = node["refine_dropped"].as<int>();
      if (node["refine_followed"]) r.refine_followed = node["refine_followed"].as<int>();
      if (node["refine_significance"]) {
        r.refine_significance = node["refine_significance"].as<double>();
        r.refine_kept_vo = node["refine_kept_vo"].as<bool>();
      }
      r.refine_mean_shift = node["refine_mean_shift"].as<double>();
      r.refine_max_shift = node["refine_max_shift"].as<double>();
      r.refine_max_yaw_deg = node["refine_max_yaw_deg"].as<double>();
      r.refine_final_cost = node["refine_final_cost"].as<double>();
    }
    // ... and records written before the pose-source comparison none of these.
    if (node["source_gap_m"]) {
      r.source_gap_m = node["source_gap_m"].as<double>();
      r.source_scale = node["source_scale"].as<double>();
    }
    r.has_position = node["has_position"].as<bool>();
    r.latitude = node["latitude"].as<double>();
    r.longitude = node["longitude"].as<double>();
    r.tile = node["tile"].as<std::string>();
    r.hash = node["hash"].as<std::string>();
    for (const auto& file : node["files"]) r.files.push_back(file.as<std::string>());
  } catch (const YAML::Exception& e) {
    throw InputError(source, 1, Concat("bad item record: ", e.what()));
  }
  if (r.status != "ok" && r.status != "skipped") {
    throw InputError(source, 1, Concat("bad item status '", r.status, "'"));
  }
  // Out-of-range numbers are corruption, and a huge one would not survive
  // the fixed-point text round trip (found by fuzzing).
  auto check_range = [&](double value, double lo, double hi, const char* name) {
    if (!(value >= lo && value <= hi)) {
      throw InputError(source, 1,
                       Concat("item record ", name, " ", value, " outside [", lo, ", ", hi, "]"));
    }
  };
  check_range(r.coverage, 0.0, 1.0, "coverage");
  check_range(r.mean_density, 0.0, 1e9, "mean_density");
  check_range(r.refine_mean_shift, 0.0, 1e3, "refine_mean_shift");
  check_range(r.refine_max_shift, 0.0, 1e3, "refine_max_shift");
  check_range(r.refine_max_yaw_deg, 0.0, 180.0, "refine_max_yaw_deg");
  check_range(r.refine_final_cost, 0.0, 1e3, "refine_final_cost");
  check_range(r.source_gap_m, -1.0, 1e6, "source_gap_m");
  check_range(r.source_scale, 0.0, 1e6, "source_scale");
  check_range(r.latitude, -90.0, 90.0, "latitude");
  check_range(r.longitude, -180.0, 180.0, "longitude");
  return r;
}

std::string FormatManifestCsv(const std::vector<PairRecord>& records) {
  std::string out =
      "id,traversal,timestamp,split,status,reason,frames_considered,frames_used,frames_missing,"
      "coverage,mean_density,latitude,longitude,tile,hash,poses,refine_views,refine_fallbacks,"
      "refine_dropped,refine_followed,refine_mean_shift,refine_max_shift,refine_max_yaw_deg,"
      "refine_final_cost,"
      "refine_significance,refine_kept_vo,source_gap_m,"
      "source_scale,files\n";
  for (const auto& r : records) {
    out += Concat(CsvField(r.id), ",", CsvField(r.traversal), ",", r.timestamp, ",", r.split, ",",
                  r.status, ",", CsvField(r.reason), ",", r.frames_considered, ",", r.frames_used,
                  ",", r.frames_missing, ",", Number(r.coverage, 6), ",", Number(r.mean_density, 6),
                  ",", r.has_position ? Number(r.latitude, 9) : "", ",",
                  r.has_position ? Number(r.longitude, 9) : "", ",", CsvField(r.tile), ",", r.hash,
                  ",", r.poses, ",", r.refine_views, ",", r.refine_fallbacks, ",", r.refine_dropped,
                  ",", r.refine_followed, ",", Number(r.refine_mean_shift, 6), ",",
                  Number(r.refine_max_shift, 6), ",", Number(r.refine_max_yaw_deg, 6), ",",
                  Number(r.refine_final_cost, 9), ",", Number(r.refine_significance, 6), ",",
                  r.refine_kept_vo ? 1 : 0, ",", Number(r.source_gap_m, 6), ",",
                  Number(r.source_scale, 6), ",", CsvField(JoinStrings(r.files, ";")), "\n");
  }
  return out;
}

std::string FormatManifestJsonl(const std::vector<PairRecord>& records) {
  std::string out;
  for (const auto& r : records) out += FormatRecordJson(r) + "\n";
  return out;
}

std::string FormatGeoJson(const std::vector<PairRecord>& records) {
  std::string out = "{\"type\":\"FeatureCollection\",\"features\":[";
  bool first = true;
  for (const auto& r : records) {
    if (r.status != "ok" || !r.has_position) continue;
    out += first ? "\n" : ",\n";
    first = false;
    out += Concat("{\"type\":\"Feature\",\"geometry\":{\"type\":\"Point\",\"coordinates\":[",
                  Number(r.longitude, 9), ",", Number(r.latitude, 9),
                  "]},\"properties\":{\"id\":", Quote(r.id), ",\"traversal\":", Quote(r.traversal),
                  ",\"timestamp\":", r.timestamp, ",\"split\":", Quote(r.split),
                  ",\"coverage\":", Number(r.coverage, 6), "}}");
  }
  out += "\n]}\n";
  return out;
}

}  // namespace bipm
