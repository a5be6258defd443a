#include "dataset/manifest_check.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <unordered_set>

#include "core/error.h"
#include "core/files.h"
#include "core/log.h"
#include "dataset/manifest_select.h"
#include "robotcar/inspect.h"
#include "robotcar/traversal.h"

namespace bipm {
namespace {

std::string Percent(double fraction) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100.0 * fraction << "%";
  return out.str();
}

// (begin, end] spans of unknown motion, one per VO chain break.
std::vector<std::pair<int64_t, int64_t>> BreakSpans(const VoData& vo) {
  std::vector<std::pair<int64_t, int64_t>> spans;
  for (size_t index : vo.break_rows) {
    const int64_t end = vo.rows[index].source_timestamp;
    const int64_t begin = index > 0 ? vo.rows[index - 1].source_timestamp : end;
    spans.emplace_back(begin, end);
  }
  return spans;
}

bool InBreak(const std::vector<std::pair<int64_t, int64_t>>& spans, int64_t t) {
  return std::any_of(spans.begin(), spans.end(),
                     [t](const auto& span) { return t > span.first && t < span.second; });
}

// <ts>.png files in `dir` whose timestamp is not listed.
size_t CountUnlisted(const fs::path& dir, const std::vector<int64_t>& listed) {
  const std::unordered_set<int64_t> known(listed.begin(), listed.end());
  size_t unlisted = 0;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    int64_t timestamp = 0;
    if (it->path().extension() == ".png" && ParseInt64(it->path().stem().string(), &timestamp) &&
        known.count(timestamp) == 0) {
      ++unlisted;
    }
  }
  return unlisted;
}

}  // namespace

const char* VerdictName(TraversalVerdict verdict) {
  switch (verdict) {
    case TraversalVerdict::kOk:
      return "OK";
    case TraversalVerdict::kIncomplete:
      return "INCOMPLETE";
    case TraversalVerdict::kMissing:
      return "MISSING";
  }
  return "?";
}

void CheckDirectory(const fs::path& dir) {
  std::error_code ec;
  BIPM_CHECK(dir.empty() || fs::is_directory(dir, ec), dir.string(), " is not a directory");
}

void CheckCameraDir(const std::string& camera) {
  const auto& known = KnownCameraDirs();
  BIPM_CHECK(std::find(known.begin(), known.end(), camera) != known.end(), "unknown camera '",
             camera,
             "' (stereo/centre, stereo/left, stereo/right, mono_left, mono_right, mono_rear)");
}

void ManifestCheckOptions::Validate() const { ValidateFields(*this, "manifest check"); }

std::string ManifestCheckOptions::CommandLine() const {
  return FieldsCommandLine(*this, "bipm manifest check");
}

void EstimateLabels(const std::vector<int64_t>& frame_times, const VoData& vo, int stride,
                    double min_motion, size_t* label_frames, size_t* moving_labels) {
  *label_frames = 0;
  *moving_labels = 0;
  if (vo.trajectory.empty() || stride < 1) return;
  const auto spans = BreakSpans(vo);
  bool have_previous = false;
  int64_t previous = 0;
  for (size_t i = 0; i < frame_times.size(); i += static_cast<size_t>(stride)) {
    const int64_t t = frame_times[i];
    if (!vo.trajectory.Covers(t) || InBreak(spans, t)) continue;
    ++*label_frames;
    if (have_previous && min_motion > 0 && vo.Continuous(previous, t)) {
      const auto relative = vo.trajectory.Relative(previous, t);
      if (relative && relative->translation().norm() < min_motion) continue;
    }
    ++*moving_labels;
    have_previous = true;
    previous = t;
  }
}

std::string TraversalCheck::VerdictLine() const {
  std::ostringstream out;
  out << name << ": " << VerdictName(verdict) << ": ";
  if (verdict == TraversalVerdict::kOk) {
    out << frames << " frames, VO " << Percent(vo_coverage) << ", INS "
        << (has_ins ? Percent(ins_coverage) : std::string("absent")) << ", ~" << moving_labels
        << " labels (" << label_frames << " frames in the work list)";
  } else {
    out << JoinStrings(reasons, "; ");
  }
  return out.str();
}

namespace {

// The camera's images: counts, and what makes the traversal incomplete.
void CheckCameraImages(const CameraReport& camera, const CameraStream& stream,
                       const ManifestCheckOptions& options, TraversalCheck* check) {
  check->frames = camera.frames;
  check->images_missing = camera.images_missing;
  check->images_bad = camera.images_bad;
  if (stream.timestamps_file.empty()) {
    check->reasons.push_back("no timestamps file for " + options.camera +
                             " (frames listed from the directory)");
  } else {
    check->images_unlisted = CountUnlisted(stream.image_dir, stream.timestamps);
  }
  if (check->images_missing > 0 && check->images_missing < check->frames) {
    check->reasons.push_back(Concat(check->images_missing, " of ", check->frames, " ",
                                    options.camera, " images missing"));
  }
  if (check->images_bad > 0) {
    check->reasons.push_back(Concat(check->images_bad, " of ", camera.images_checked, " ",
                                    options.camera, " images unreadable"));
  }
  if (check->images_unlisted > 0) {
    check->notes.push_back(Concat(check->images_unlisted, " ", options.camera,
                                  " images not in the timestamps file (ignored)"));
  }
  if (!camera.gaps.empty()) {
    check->notes.push_back(Concat(camera.gaps.size(), " gaps in the ", options.camera,
                                  " timestamps (> 1.5x the median frame period)"));
  }
  if (!options.models_dir.empty() && !camera.model_ok) {
    check->reasons.push_back("camera model: " + camera.model_status);
  }
}

// VO: present, readable, covering enough frames; then the label estimate.
void CheckVo(const TraversalReport& report, const Traversal& traversal, const CameraReport* camera,
             const CameraStream* stream, const ManifestCheckOptions& options,
             TraversalCheck* check) {
  check->has_vo = traversal.vo.has_value();
  check->vo_rows = report.vo.rows;
  check->vo_chain_breaks = report.vo.chain_breaks;
  if (!report.vo.present) {
    check->reasons.push_back("no vo/vo.csv");
    return;
  }
  if (!check->has_vo || traversal.vo->trajectory.empty()) {
    check->has_vo = false;
    check->reasons.push_back("vo/vo.csv unreadable");
    return;
  }
  if (stream == nullptr) return;
  const auto spans = BreakSpans(*traversal.vo);
  size_t covered = 0;
  for (int64_t t : stream->timestamps) {
    if (traversal.vo->trajectory.Covers(t) && !InBreak(spans, t)) ++covered;
  }
  check->vo_coverage =
      stream->timestamps.empty() ? 0.0 : static_cast<double>(covered) / stream->timestamps.size();
  if (check->vo_coverage < options.min_vo_coverage) {
    check->reasons.push_back(Concat("VO covers only ", Percent(check->vo_coverage),
                                    " of the frames (need ", Percent(options.min_vo_coverage),
                                    ")"));
  }
  if (check->vo_chain_breaks > 0) {
    check->notes.push_back(Concat(check->vo_chain_breaks, " VO chain breaks (",
                                  camera ? camera->frames_in_vo_breaks : 0,
                                  " frames inside them are not used)"));
  }
  EstimateLabels(stream->timestamps, *traversal.vo, options.stride, options.min_motion,
                 &check->label_frames, &check->moving_labels);
}

// INS (needed only with --require-ins) and GPS.
void CheckInsAndGps(const TraversalReport& report, const CameraReport* camera,
                    const ManifestCheckOptions& options, TraversalCheck* check) {
  check->has_ins = report.ins.loaded && report.ins.rows > 0;
  if (camera != nullptr) check->ins_coverage = check->has_ins ? camera->ins_coverage : 0.0;
  if (!check->has_ins) {
    const std::string what = report.ins.present ? "gps/ins.csv unreadable" : "no gps/ins.csv";
    if (options.require_ins) {
      check->reasons.push_back(what);
    } else {
      check->notes.push_back(what + " (labels get no latitude/longitude)");
    }
  }
  if (!report.gps.present) check->notes.push_back("no gps/gps.csv");
}

}  // namespace

TraversalCheck CheckTraversal(const fs::path& dir, const std::string& name,
                              const ManifestCheckOptions& options) {
  TraversalCheck check;
  check.name = name;
  check.dir = dir;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    check.verdict = TraversalVerdict::kMissing;
    check.reasons.push_back("no directory " + dir.string());
    return check;
  }
  TraversalReport report;
  Traversal traversal;
  try {
    InspectOptions inspect;
    inspect.traversal_dir = dir;
    inspect.camera = options.camera;
    inspect.models_dir = options.models_dir;
    inspect.extrinsics_dir = options.extrinsics_dir;
    inspect.check_images = options.check_images;
    report = InspectTraversal(inspect);
    // The report has counts only; the label estimate needs the VO poses.
    OpenTraversalOptions open;
    open.read_ins = false;
    open.read_gps = false;
    traversal = OpenTraversal(dir, open);
  } catch (const std::exception& e) {
    check.verdict = TraversalVerdict::kIncomplete;
    check.reasons.push_back(Concat("unreadable: ", e.what()));
    return check;
  }
  check.problems = report.problems;
  for (const auto& stream : traversal.cameras) {
    check.sensors.push_back(Concat(stream.camera_dir, " (", stream.timestamps.size(), " frames)"));
  }
  if (report.vo.present) check.sensors.push_back("vo");
  if (report.ins.present) check.sensors.push_back("ins");
  if (report.gps.present) check.sensors.push_back("gps");
  for (const auto& fatal : report.fatal) check.reasons.push_back(fatal);

  const CameraReport* camera = nullptr;
  for (const auto& candidate : report.cameras) {
    if (candidate.camera_dir == options.camera) camera = &candidate;
  }
  const CameraStream* stream = traversal.FindCamera(options.camera);
  if (camera != nullptr && stream != nullptr) CheckCameraImages(*camera, *stream, options, &check);
  CheckVo(report, traversal, camera, stream, options, &check);
  CheckInsAndGps(report, camera, options, &check);
  if (check.reasons.empty() && check.moving_labels == 0) {
    check.reasons.push_back("no frame would become a label");
  }
  check.verdict = check.reasons.empty() ? TraversalVerdict::kOk : TraversalVerdict::kIncomplete;
  return check;
}

size_t ManifestCheckReport::CountVerdict(TraversalVerdict verdict) const {
  return std::count_if(traversals.begin(), traversals.end(),
                       [verdict](const TraversalCheck& check) { return check.verdict == verdict; });
}

size_t ManifestCheckReport::EstimatedLabels() const {
  size_t labels = 0;
  for (const auto& check : traversals) {
    if (check.verdict == TraversalVerdict::kOk) labels += check.moving_labels;
  }
  return labels;
}

ManifestCheckReport RunManifestCheck(const ManifestCheckOptions& given) {
  ManifestCheckOptions options = given;
  while (options.camera.size() > 1 && options.camera.back() == '/') options.camera.pop_back();
  options.Validate();
  const TraversalList list = ReadTraversalList(options.list_file);
  ManifestCheckReport report;
  report.options = options;
  report.list_hash = list.content_hash;
  for (const auto& name : list.names) {
    LogDebug("manifest check: ", name);
    report.traversals.push_back(CheckTraversal(options.root / name, name, options));
  }
  if (!options.out.empty()) {
    if (options.out.has_parent_path()) CreateDirectories(options.out.parent_path());
    WriteFileAtomic(options.out, FormatManifestCheckCsv(report));
  }
  return report;
}

std::string FormatManifestCheck(const ManifestCheckReport& report) {
  const int max_problems = report.options.max_problems;
  std::ostringstream out;
  for (const auto& check : report.traversals) {
    out << check.VerdictLine() << "\n";
    if (check.verdict == TraversalVerdict::kMissing) continue;
    out << "  sensors: " << (check.sensors.empty() ? "none" : JoinStrings(check.sensors, ", "))
        << "\n";
    if (check.has_vo) {
      out << "  vo: " << check.vo_rows << " poses, " << check.vo_chain_breaks << " chain breaks";
      if (check.frames > 0)
        out << ", continuous over " << Percent(check.vo_coverage) << " of the frames";
      out << "\n";
    }
    for (const auto& note : check.notes) out << "  note: " << note << "\n";
    const size_t shown = max_problems < 0
                             ? check.problems.size()
                             : std::min(check.problems.size(), static_cast<size_t>(max_problems));
    for (size_t i = 0; i < shown; ++i) out << "  problem: " << check.problems[i].ToString() << "\n";
    if (shown < check.problems.size()) {
      out << "  ... and " << check.problems.size() - shown << " more problems (bipm info "
          << check.dir.string() << " lists them all)\n";
    }
  }
  out << "manifest check: " << report.CountVerdict(TraversalVerdict::kOk) << " OK, "
      << report.CountVerdict(TraversalVerdict::kIncomplete) << " INCOMPLETE, "
      << report.CountVerdict(TraversalVerdict::kMissing) << " MISSING of "
      << report.traversals.size() << " traversals (" << report.options.list_file.string()
      << ", hash " << report.list_hash << "); ~" << report.EstimatedLabels()
      << " labels from the OK ones (camera " << report.options.camera << ", stride "
      << report.options.stride << ", min motion " << report.options.min_motion << " m)\n";
  return out.str();
}

std::string FormatManifestCheckCsv(const ManifestCheckReport& report) {
  std::ostringstream out;
  out << "# " << report.options.CommandLine() << "; list hash " << report.list_hash << "\n";
  out << "traversal,verdict,frames,images_missing,images_unlisted,images_bad,vo,vo_coverage,ins,"
         "ins_coverage,label_frames,estimated_labels,reasons\n";
  for (const auto& check : report.traversals) {
    out << check.name << "," << VerdictName(check.verdict) << "," << check.frames << ","
        << check.images_missing << "," << check.images_unlisted << "," << check.images_bad << ","
        << (check.has_vo ? 1 : 0) << "," << std::fixed << std::setprecision(4) << check.vo_coverage
        << "," << (check.has_ins ? 1 : 0) << "," << check.ins_coverage << "," << check.label_frames
        << "," << check.moving_labels << "," << CsvField(JoinStrings(check.reasons, "; ")) << "\n";
    out.unsetf(std::ios::fixed);
  }
  return out.str();
}

}  // namespace bipm
