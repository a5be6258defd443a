#include "robotcar/inspect.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <sstream>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "robotcar/extrinsics.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"

namespace bipm {
namespace {

namespace fs = std::filesystem;

bool Exists(const fs::path& path) {
  std::error_code ec;
  return fs::exists(path, ec);
}

double Seconds(int64_t us) { return static_cast<double>(us) * 1e-6; }

std::string FormatSeconds(int64_t us) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(3) << Seconds(us) << " s";
  return out.str();
}

std::string FormatPercent(double fraction) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100.0 * fraction << "%";
  return out.str();
}

int64_t MedianPeriod(const std::vector<int64_t>& timestamps) {
  if (timestamps.size() < 2) return 0;
  std::vector<int64_t> periods;
  periods.reserve(timestamps.size() - 1);
  for (size_t i = 1; i < timestamps.size(); ++i)
    periods.push_back(timestamps[i] - timestamps[i - 1]);
  std::nth_element(periods.begin(), periods.begin() + periods.size() / 2, periods.end());
  return periods[periods.size() / 2];
}

double CoveredFraction(const std::vector<int64_t>& timestamps, int64_t first, int64_t last) {
  if (timestamps.empty()) return 0;
  const auto begin = std::lower_bound(timestamps.begin(), timestamps.end(), first);
  const auto end = std::upper_bound(timestamps.begin(), timestamps.end(), last);
  return end > begin ? static_cast<double>(end - begin) / timestamps.size() : 0.0;
}

void CheckModel(const InspectOptions& options, CameraReport* camera,
                std::vector<Problem>* problems) {
  if (options.models_dir.empty()) {
    camera->model_status = camera->model_name + " (not checked: no --models-dir)";
    return;
  }
  const fs::path intrinsics = options.models_dir / (camera->model_name + ".txt");
  const fs::path lut = options.models_dir / (camera->model_name + "_distortion_lut.bin");
  std::vector<std::string> faults;
  if (!Exists(intrinsics)) {
    AddProblem(problems, intrinsics.string(), 0,
               "camera model file missing (needed by " + camera->camera_dir + ")");
    faults.push_back("intrinsics missing");
  } else {
    try {
      ReadSdkIntrinsics(intrinsics);
    } catch (const InputError& e) {
      AddProblem(problems, e.file(), e.line(), std::string("bad camera model: ") + e.what());
      faults.push_back("intrinsics unreadable");
    }
  }
  if (!Exists(lut)) {
    AddProblem(problems, lut.string(), 0,
               "distortion LUT missing (needed by " + camera->camera_dir + ")");
    faults.push_back("LUT missing");
  } else {
    std::error_code ec;
    const uintmax_t bytes = fs::file_size(lut, ec);
    if (camera->image_width > 0) {
      const uintmax_t needed = 2ull * 8ull * static_cast<uintmax_t>(camera->image_width) *
                               static_cast<uintmax_t>(camera->image_height);
      if (ec || bytes != needed) {
        AddProblem(problems, lut.string(), 0,
                   Concat("distortion LUT has ", bytes, " bytes but ", camera->image_width, "x",
                          camera->image_height, " images need 2*", camera->image_width, "*",
                          camera->image_height, "*8 = ", needed));
        faults.push_back("LUT does not fit the images");
      }
    } else if (ec || bytes == 0 || bytes % 16 != 0) {
      AddProblem(problems, lut.string(), 0,
                 Concat("distortion LUT has ", bytes,
                        " bytes, not a whole number of (x, y) float64 pairs"));
      faults.push_back("LUT malformed");
    }
  }
  if (faults.empty()) {
    camera->model_ok = true;
    camera->model_status = "robotcar LUT model " + camera->model_name +
                           " (intrinsics and LUT found" +
                           (camera->image_width > 0 ? ", LUT fits the images)" : ")");
  } else {
    std::string joined;
    for (const auto& fault : faults) joined += (joined.empty() ? "" : ", ") + fault;
    camera->model_status = "robotcar LUT model " + camera->model_name + " in " +
                           options.models_dir.string() + ": " + joined;
  }
}

void CheckImages(const InspectOptions& options, const Traversal& traversal,
                 const CameraStream& stream, CameraReport* camera, std::vector<Problem>* problems) {
  const size_t n = stream.timestamps.size();
  std::vector<char> exists(n, 0);
  tbb::parallel_for(size_t{0}, n, [&](size_t i) {
    exists[i] = Exists(traversal.ImagePath(stream, stream.timestamps[i])) ? 1 : 0;
  });
  const std::string listed_in =
      stream.timestamps_file.empty() ? "the directory" : stream.timestamps_file.filename().string();
  for (size_t i = 0; i < n; ++i) {
    if (exists[i]) continue;
    ++camera->images_missing;
    AddProblem(problems, traversal.ImagePath(stream, stream.timestamps[i]).string(), 0,
               Concat("frame ", stream.timestamps[i], " listed in ", listed_in,
                      " but the image is missing"));
  }
  // The image size comes from the first image whose header reads.
  for (size_t i = 0; i < n && camera->image_width == 0; ++i) {
    if (!exists[i]) continue;
    try {
      const PngHeader header = ReadPngHeader(traversal.ImagePath(stream, stream.timestamps[i]));
      camera->image_width = header.width;
      camera->image_height = header.height;
    } catch (const InputError&) {
      // Reported below when decoding, or stays unknown.
    }
    if (!options.check_images && i > 16) break;
  }
  if (!options.check_images) return;
  BayerPattern pattern = DefaultBayerPattern(stream.camera_dir);
  std::vector<std::string> errors(n);
  tbb::parallel_for(size_t{0}, n, [&](size_t i) {
    if (!exists[i]) return;
    try {
      LoadBayerImage(traversal.ImagePath(stream, stream.timestamps[i]), pattern,
                     camera->image_width, camera->image_height);
    } catch (const InputError& e) {
      errors[i] = e.what();
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  });
  for (size_t i = 0; i < n; ++i) {
    if (!exists[i]) continue;
    ++camera->images_checked;
    if (errors[i].empty()) continue;
    ++camera->images_bad;
    const std::string file = traversal.ImagePath(stream, stream.timestamps[i]).string();
    std::string message = errors[i];
    if (message.rfind(file + ": ", 0) == 0) message = message.substr(file.size() + 2);
    AddProblem(problems, file, 0, Concat("frame ", stream.timestamps[i], ": ", message));
  }
}

PoseSourceReport SourceReport(const std::string& name, const fs::path& file,
                              const std::vector<int64_t>& timestamps, bool loaded) {
  PoseSourceReport report;
  report.name = name;
  report.file = file;
  report.present = Exists(file);
  report.loaded = loaded;
  if (loaded && !timestamps.empty()) {
    report.rows = timestamps.size();
    report.first_timestamp = timestamps.front();
    report.last_timestamp = timestamps.back();
    if (report.last_timestamp > report.first_timestamp) {
      report.rate_hz = (report.rows - 1) / Seconds(report.last_timestamp - report.first_timestamp);
    }
  }
  return report;
}

}  // namespace

void InspectOptions::Validate() const { ValidateFields(*this, "info"); }

void InspectOptions::CheckInspectDirectory(const fs::path& dir) {
  std::error_code ec;
  BIPM_CHECK(dir.empty() || fs::is_directory(dir, ec), "directory ", dir.string(),
             " does not exist");
}

void InspectOptions::CheckInspectCamera(const std::string& camera) {
  if (camera.empty()) return;
  const auto& known = KnownCameraDirs();
  std::string dir = camera;
  while (!dir.empty() && dir.back() == '/') dir.pop_back();
  BIPM_CHECK(std::find(known.begin(), known.end(), dir) != known.end(), "unknown camera '", camera,
             "' (expected stereo/centre, stereo/left, stereo/right, mono_left, mono_right or "
             "mono_rear)");
}

namespace {

// The timestamps of one pose source.
struct PoseTimes {
  std::vector<int64_t> vo, ins, gps;
};

// What VO, INS and GPS hold.
PoseTimes ReportSources(const Traversal& traversal, TraversalReport* report) {
  PoseTimes times;
  if (traversal.vo) times.vo = traversal.vo->trajectory.timestamps();
  if (traversal.ins) times.ins = traversal.ins->trajectory.timestamps();
  if (traversal.gps) {
    for (const auto& row : traversal.gps->rows) times.gps.push_back(row.timestamp);
  }
  report->vo =
      SourceReport("VO", traversal.root / "vo" / "vo.csv", times.vo, traversal.vo.has_value());
  if (traversal.vo) {
    report->vo.chain_breaks = traversal.vo->break_rows.size();
    report->vo.rows = traversal.vo->rows.size();  // CSV rows; the trajectory has one pose more
  }
  report->ins =
      SourceReport("INS", traversal.root / "gps" / "ins.csv", times.ins, traversal.ins.has_value());
  if (traversal.ins) {
    report->ins.rows_not_good = traversal.ins->rows_not_good;
    report->ins.note = traversal.ins_extrinsics_applied
                           ? "poses of the vehicle (extrinsics/ins.txt applied)"
                           : "poses of the INS itself (no --extrinsics-dir)";
  }
  report->gps =
      SourceReport("GPS", traversal.root / "gps" / "gps.csv", times.gps, traversal.gps.has_value());
  return times;
}

// Frame count, span, rate and the gaps of more than gap_factor periods.
void FrameTiming(const CameraStream& stream, const InspectOptions& options, CameraReport* camera,
                 std::vector<Problem>* problems) {
  camera->frames = stream.timestamps.size();
  if (!stream.timestamps.empty()) {
    camera->first_timestamp = stream.timestamps.front();
    camera->last_timestamp = stream.timestamps.back();
  }
  camera->median_period_us = MedianPeriod(stream.timestamps);
  if (camera->median_period_us > 0) camera->frame_rate_hz = 1e6 / camera->median_period_us;
  const std::string source_file =
      stream.timestamps_file.empty() ? stream.image_dir.string() : stream.timestamps_file.string();
  for (size_t i = 1; i < stream.timestamps.size(); ++i) {
    const int64_t period = stream.timestamps[i] - stream.timestamps[i - 1];
    if (camera->median_period_us > 0 && period > options.gap_factor * camera->median_period_us) {
      camera->gaps.push_back({stream.timestamps[i - 1], stream.timestamps[i]});
      AddProblem(problems, source_file, 0,
                 Concat(stream.camera_dir, ": gap of ", FormatSeconds(period), " between frames ",
                        stream.timestamps[i - 1], " and ", stream.timestamps[i], " (about ",
                        std::llround(static_cast<double>(period) / camera->median_period_us) - 1,
                        " frames missing)"));
    }
  }
}

void CheckExtrinsics(const InspectOptions& options, const CameraStream& stream,
                     CameraReport* camera, std::vector<Problem>* problems) {
  if (options.extrinsics_dir.empty()) {
    camera->extrinsics_status = "not checked (no --extrinsics-dir)";
    return;
  }
  const fs::path file = options.extrinsics_dir / ExtrinsicsFileForCamera(stream.camera_dir);
  try {
    ReadExtrinsics(file);
    camera->extrinsics_status = file.string() + " read";
  } catch (const InputError& e) {
    std::string message = e.what();
    AddProblem(problems, e.file(), e.line(),
               message.substr(std::min(message.size(), message.find(": ") + 2)));
    camera->extrinsics_status = file.string() + " unusable";
  }
}

// The share of the frames each pose source covers; the frames inside VO breaks.
void PoseCoverage(const Traversal& traversal, const CameraStream& stream, const PoseTimes& times,
                  CameraReport* camera) {
  if (!times.vo.empty()) {
    camera->vo_coverage = CoveredFraction(stream.timestamps, times.vo.front(), times.vo.back());
    for (size_t index : traversal.vo->break_rows) {
      const auto& rows = traversal.vo->rows;
      const int64_t begin = rows[index - 1].source_timestamp, end = rows[index].source_timestamp;
      camera->frames_in_vo_breaks +=
          std::lower_bound(stream.timestamps.begin(), stream.timestamps.end(), end) -
          std::upper_bound(stream.timestamps.begin(), stream.timestamps.end(), begin);
    }
  }
  if (!times.ins.empty()) {
    camera->ins_coverage = CoveredFraction(stream.timestamps, times.ins.front(), times.ins.back());
  }
  if (!times.gps.empty()) {
    camera->gps_coverage = CoveredFraction(stream.timestamps, times.gps.front(), times.gps.back());
  }
}

CameraReport InspectCamera(const Traversal& traversal, const CameraStream& stream,
                           const PoseTimes& times, const InspectOptions& options,
                           std::vector<Problem>* problems) {
  CameraReport camera;
  camera.camera_dir = stream.camera_dir;
  camera.image_dir = stream.image_dir;
  camera.timestamps_source =
      stream.timestamps_file.empty() ? "directory listing" : stream.timestamps_file.string();
  camera.bayer_pattern = BayerPatternName(DefaultBayerPattern(stream.camera_dir));
  camera.model_name = SdkModelNameForCamera(stream.camera_dir);
  FrameTiming(stream, options, &camera, problems);
  CheckImages(options, traversal, stream, &camera, problems);
  CheckModel(options, &camera, problems);
  CheckExtrinsics(options, stream, &camera, problems);
  PoseCoverage(traversal, stream, times, &camera);
  return camera;
}

// What makes the traversal unusable: no camera (or not the one asked for),
// or a camera none of whose images exists.
void FatalProblems(const Traversal& traversal, const InspectOptions& options,
                   TraversalReport* report) {
  if (traversal.cameras.empty()) {
    report->fatal.push_back(
        "no cameras found (looked for stereo.timestamps with stereo/centre|left|right and "
        "mono_left|mono_right|mono_rear with their .timestamps)");
  } else if (report->cameras.empty()) {
    report->fatal.push_back("camera '" + options.camera + "' not found in this traversal");
  }
  for (const auto& camera : report->cameras) {
    if (camera.frames > 0 && camera.images_missing == camera.frames) {
      report->fatal.push_back(camera.camera_dir + ": none of the " + Concat(camera.frames) +
                              " listed images exists");
    }
  }
}

}  // namespace

TraversalReport InspectTraversal(const InspectOptions& options) {
  options.Validate();
  OpenTraversalOptions open_options;
  open_options.extrinsics_dir = options.extrinsics_dir;
  const Traversal traversal = OpenTraversal(options.traversal_dir, open_options);

  TraversalReport report;
  report.root = traversal.root;
  report.options = options;
  report.problems = traversal.problems;
  const PoseTimes times = ReportSources(traversal, &report);

  std::string camera_filter = options.camera;
  while (!camera_filter.empty() && camera_filter.back() == '/') camera_filter.pop_back();
  for (const auto& stream : traversal.cameras) {
    if (!camera_filter.empty() && stream.camera_dir != camera_filter) continue;
    CameraReport camera = InspectCamera(traversal, stream, times, options, &report.problems);
    if (camera.frames > 0) {
      if (report.cameras.empty() || camera.first_timestamp < report.first_timestamp) {
        report.first_timestamp = camera.first_timestamp;
      }
      report.last_timestamp = std::max(report.last_timestamp, camera.last_timestamp);
    }
    report.cameras.push_back(std::move(camera));
  }
  FatalProblems(traversal, options, &report);
  return report;
}

std::string FormatUtcTimestamp(int64_t timestamp_us) {
  int64_t seconds = timestamp_us / 1000000;
  int64_t micros = timestamp_us % 1000000;
  if (micros < 0) {
    micros += 1000000;
    --seconds;
  }
  const std::time_t time = static_cast<std::time_t>(seconds);
  std::tm utc{};
  if (gmtime_r(&time, &utc) == nullptr) return Concat(timestamp_us, " us");
  std::ostringstream out;
  out << std::put_time(&utc, "%Y-%m-%d %H:%M:%S") << "." << std::setw(6) << std::setfill('0')
      << micros << " UTC";
  return out.str();
}

std::string FormatTraversalReport(const TraversalReport& report) {
  std::ostringstream out;
  const auto span = [](int64_t first, int64_t last) {
    return Concat(first, " .. ", last, " (", FormatUtcTimestamp(first), ", ",
                  FormatSeconds(last - first), ")");
  };
  out << "Traversal " << report.root.string() << "\n";
  if (!report.cameras.empty()) {
    out << "  time span: " << span(report.first_timestamp, report.last_timestamp) << "\n";
  }
  out << "Cameras (" << report.cameras.size() << "):\n";
  for (const auto& camera : report.cameras) {
    out << "  " << camera.camera_dir << ": " << camera.frames << " frames (from "
        << camera.timestamps_source << ")\n";
    if (camera.frames > 0) {
      out << "    span " << span(camera.first_timestamp, camera.last_timestamp) << "\n";
    }
    if (camera.median_period_us > 0) {
      out << "    frame rate " << std::fixed << std::setprecision(2) << camera.frame_rate_hz
          << " Hz (median period " << camera.median_period_us << " us)\n";
    }
    out << "    gaps (> " << std::setprecision(1) << report.options.gap_factor
        << "x median period): " << camera.gaps.size() << "\n";
    const size_t shown = std::min<size_t>(camera.gaps.size(), 10);
    for (size_t i = 0; i < shown; ++i) {
      const auto& gap = camera.gaps[i];
      out << "      " << gap.after << " -> " << gap.before << " ("
          << FormatSeconds(gap.before - gap.after) << ")\n";
    }
    if (camera.gaps.size() > shown) out << "      ... " << camera.gaps.size() - shown << " more\n";
    out << "    images: " << camera.frames - camera.images_missing << " of " << camera.frames
        << " present, " << camera.images_missing << " missing";
    if (report.options.check_images) {
      out << ", " << camera.images_checked << " decoded, " << camera.images_bad << " bad";
    }
    if (camera.image_width > 0) {
      out << ", " << camera.image_width << "x" << camera.image_height;
    }
    out << ", Bayer " << camera.bayer_pattern << "\n";
    out << "    model: " << camera.model_status << "\n";
    out << "    extrinsics: " << camera.extrinsics_status << "\n";
    out << "    coverage of frames: VO " << FormatPercent(camera.vo_coverage) << ", INS "
        << FormatPercent(camera.ins_coverage) << ", GPS " << FormatPercent(camera.gps_coverage)
        << "; " << camera.frames_in_vo_breaks << " frames inside VO chain breaks\n";
  }
  out << "Pose sources:\n";
  for (const PoseSourceReport* source : {&report.vo, &report.ins, &report.gps}) {
    out << "  " << source->name << ": ";
    if (!source->present) {
      out << "absent (" << source->file.string() << ")\n";
      continue;
    }
    if (!source->loaded) {
      out << source->file.string() << " present but unusable (see problems)\n";
      continue;
    }
    out << source->file.string() << ": " << source->rows << " rows, "
        << span(source->first_timestamp, source->last_timestamp) << ", " << std::fixed
        << std::setprecision(1) << source->rate_hz << " Hz";
    if (source->name == "VO") out << ", " << source->chain_breaks << " chain breaks";
    if (source->name == "INS") {
      out << ", " << source->rows_not_good << " rows not INS_SOLUTION_GOOD; " << source->note;
    }
    out << "\n";
  }
  out << "Problems (" << report.problems.size() << "):\n";
  for (const auto& problem : report.problems) out << "  warning: " << problem.ToString() << "\n";
  for (const auto& fatal : report.fatal) out << "  error: " << fatal << "\n";
  if (report.ok()) {
    out << "Result: usable, " << report.problems.size() << " warnings\n";
  } else {
    out << "Result: NOT usable (" << report.fatal.size() << " structural errors)\n";
  }
  return out.str();
}

}  // namespace bipm
