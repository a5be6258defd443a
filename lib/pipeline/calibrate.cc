#include "pipeline/calibrate.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "bev/rig.h"
#include "calib/alignment_overlay.h"
#include "calib/frame_pairs.h"
#include "core/error.h"
#include "core/files.h"
#include "core/log.h"
#include "core/parallel.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"

namespace bipm {
namespace {

constexpr double kDeg = M_PI / 180.0;

std::string Fixed(double value, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

// Rounds so that the saved file does not show the last-bit differences that
// Ceres' multi-threaded cost summation can cause.
double RoundTo(double value, double step) { return std::round(value / step) * step; }

std::string PathString(const fs::path& path) {
  return fs::absolute(path).lexically_normal().string();
}

// Grey [0, 1] undistorted image of one frame.
cv::Mat LoadUndistortedGrey(const fs::path& png, BayerPattern pattern, const Calibration& calib,
                            const CameraModel& camera) {
  const cv::Mat bgr =
      LoadBayerImage(png, pattern, calib.demosaic, calib.image_width, calib.image_height);
  cv::Mat grey8, grey;
  cv::cvtColor(bgr, grey8, cv::COLOR_BGR2GRAY);
  grey8.convertTo(grey, CV_32F, 1.0 / 255.0);
  return camera.Undistort(grey);
}

// Undistorted pixels that show the road side of the lens and not the ego vehicle.
cv::Mat UsableMask(const Rig& rig) {
  cv::Mat map_x, map_y, ego_undistorted;
  rig.camera->UndistortMaps(&map_x, &map_y);
  cv::remap(rig.ego_mask, ego_undistorted, map_x, map_y, cv::INTER_NEAREST, cv::BORDER_CONSTANT,
            cv::Scalar(255));
  cv::Mat usable = (ego_undistorted == 0) & (map_x >= 0) & (map_y >= 0);
  return usable;
}

// Paths in the file stay valid when the refined file lands in another directory.
void MakePathsAbsoluteIfMoved(Calibration* calib, const fs::path& output) {
  const fs::path out_dir = fs::absolute(output).parent_path().lexically_normal();
  const fs::path in_dir = fs::absolute(calib->base_dir).lexically_normal();
  if (out_dir == in_dir) return;
  for (std::string* path :
       {&calib->model.models_dir, &calib->model.opencv_yaml, &calib->ego_mask.png}) {
    if (!path->empty() && fs::path(*path).is_relative()) *path = PathString(calib->Resolve(*path));
  }
  calib->base_dir = out_dir;
}

std::string PlaneYaml(const std::string& indent, const PlaneParameters& p) {
  std::ostringstream out;
  out << indent << "height_m: " << Fixed(p.plane.height, 6) << "\n"
      << indent << "pitch_deg: " << Fixed(p.plane.pitch / kDeg, 5) << "\n"
      << indent << "roll_deg: " << Fixed(p.plane.roll / kDeg, 5) << "\n"
      << indent << "yaw_offset_deg: " << Fixed(p.yaw_offset / kDeg, 5) << "\n";
  return out.str();
}

}  // namespace

void CalibrateOptions::Validate() const {
  ValidateFields(*this, "calibrate");
  BIPM_CHECK(
      fs::absolute(output).lexically_normal() != fs::absolute(calibration).lexically_normal(),
      "calibrate: --out must not overwrite the initial calibration ", calibration.string());
  BIPM_CHECK(end == 0 || end >= start, "calibrate: need 0 <= --start <= --end (0 = open), got ",
             start, ", ", end);
  BIPM_CHECK(min_baseline <= target_baseline && target_baseline <= max_baseline,
             "calibrate: need 0 < min_baseline <= target_baseline <= max_baseline, got ",
             min_baseline, ", ", target_baseline, ", ", max_baseline);
  // The photometric options' own cross-field checks, with the values set here.
  PhotometricOptions checked = photometric;
  checked.threads = 1;
  checked.pyramid_levels = std::max(1, pyramid_levels);
  checked.finest_level = std::min(checked.finest_level, checked.pyramid_levels - 1);
  checked.Validate();
}

fs::path CalibrateOptions::ReportPath() const {
  if (!report.empty()) return report;
  fs::path path = output;
  return path.replace_extension(".report.yaml");
}

fs::path CalibrateOptions::OverlayPath() const {
  if (!overlay.empty()) return overlay;
  fs::path path = output;
  return path.replace_extension(".overlay.png");
}

std::string CalibrateReportYaml(const CalibrateOptions& options, const CalibrateResult& result) {
  const PhotometricResult& a = result.alignment;
  std::ostringstream out;
  out << "# bipm calibrate report\n"
      << "traversal: \"" << PathString(options.traversal) << "\"\n"
      << "initial_calibration: \"" << PathString(options.calibration) << "\"\n"
      << "refined_calibration: \"" << PathString(options.output) << "\"\n"
      << "camera: \"" << result.initial.camera_dir << "\"\n"
      << "pairs_used: " << a.num_pairs_used << "\n"
      << "residuals: " << a.num_residuals << "  # road pixels at the finest level\n"
      << "cost:  # Ceres cost (robustified) on the same finest-level pixels\n"
      << "  before: " << Fixed(a.initial_cost, 6) << "\n"
      << "  after: " << Fixed(a.final_cost, 6) << "\n"
      << "rms_grey:  # raw residual RMS, grey levels of [0, 1]\n"
      << "  before: " << Fixed(a.initial_rms, 6) << "\n"
      << "  after: " << Fixed(a.final_rms, 6) << "\n"
      << "  unmoved: " << Fixed(a.static_rms, 6)
      << "  # same pixel in both frames: far above `after` when the road texture moved\n"
      << "initial:\n"
      << PlaneYaml("  ", a.initial) << "refined:\n"
      << PlaneYaml("  ", a.final) << "change:\n"
      << "  height_m: " << Fixed(a.final.plane.height - a.initial.plane.height, 6) << "\n"
      << "  pitch_deg: " << Fixed((a.final.plane.pitch - a.initial.plane.pitch) / kDeg, 5) << "\n"
      << "  roll_deg: " << Fixed((a.final.plane.roll - a.initial.plane.roll) / kDeg, 5) << "\n"
      << "  yaw_offset_deg: " << Fixed((a.final.yaw_offset - a.initial.yaw_offset) / kDeg, 5)
      << "\n"
      << "stddev:  # ceres::Covariance scaled by the residual variance (optimistic)\n"
      << "  height_m: " << Fixed(a.stddev[0], 6) << "\n"
      << "  pitch_deg: " << Fixed(a.stddev[1] / kDeg, 5) << "\n"
      << "  roll_deg: " << Fixed(a.stddev[2] / kDeg, 5) << "\n"
      << "  yaw_offset_deg: " << Fixed(a.stddev[3] / kDeg, 5) << "\n"
      << "levels:\n";
  for (const LevelSummary& level : a.levels) {
    out << "  - {level: " << level.level << ", pairs: " << level.num_pairs
        << ", residuals: " << level.num_residuals
        << ", cost_before: " << Fixed(level.initial_cost, 6)
        << ", cost_after: " << Fixed(level.final_cost, 6) << ", iterations: " << level.iterations
        << ", height_m: " << Fixed(level.estimate.plane.height, 6)
        << ", pitch_deg: " << Fixed(level.estimate.plane.pitch / kDeg, 5)
        << ", roll_deg: " << Fixed(level.estimate.plane.roll / kDeg, 5) << "}\n";
  }
  out << "frame_pairs:  # [reference, target] timestamps\n";
  for (const auto& pair : result.pairs)
    out << "  - [" << pair.first << ", " << pair.second << "]\n";
  out << "options:\n" << FieldsToYaml(options);
  return out.str();
}

namespace {

// Frames of the camera in [start, end] with a VO pose.
std::vector<int64_t> CandidateFrames(const CameraStream& stream, const VoData& vo,
                                     const CalibrateOptions& options, const std::string& camera) {
  std::vector<int64_t> candidates;
  for (const int64_t ts : stream.timestamps) {
    if (options.start != 0 && ts < options.start) continue;
    if (options.end != 0 && ts > options.end) continue;
    if (vo.trajectory.Covers(ts)) candidates.push_back(ts);
  }
  BIPM_CHECK(candidates.size() >= 2, "calibrate: only ", candidates.size(), " frame(s) of ", camera,
             " with VO in the range; too few frames to determine the plane");
  return candidates;
}

std::vector<FramePairChoice> ChoosePairs(const std::vector<int64_t>& candidates, const VoData& vo,
                                         const CalibrateOptions& options) {
  FramePairSelection selection;
  selection.frames = options.frames;
  selection.min_baseline = options.min_baseline;
  selection.target_baseline = options.target_baseline;
  selection.max_baseline = options.max_baseline;
  selection.max_rotation_deg = options.max_rotation_deg;
  const std::vector<FramePairChoice> chosen = ChooseFramePairs(candidates, vo, selection);
  BIPM_CHECK(
      !chosen.empty(), "calibrate: no frame pair moves ", options.min_baseline, "-",
      options.max_baseline, " m (VO) within 10 s in the ", candidates.size(),
      " frames of the range: the vehicle is stationary; the data cannot determine the plane");
  BIPM_CHECK(static_cast<int>(chosen.size()) >= options.photometric.min_pairs, "calibrate: only ",
             chosen.size(), " frame pair(s) with enough motion (need ",
             options.photometric.min_pairs, "): too few frames to determine the plane");
  return chosen;
}

// The frames the chosen pairs need, each loaded once, in parallel, and the
// pairs whose two images loaded (a bad image drops its pairs, with a
// warning); their timestamps go to result->pairs.
void LoadPairs(const std::vector<FramePairChoice>& chosen, const std::vector<int64_t>& candidates,
               const Traversal& traversal, const CameraStream& stream, const Calibration& calib,
               const Rig& rig, std::vector<AlignmentFrame>* frames, std::vector<FramePair>* pairs,
               CalibrateResult* result) {
  std::map<size_t, int> frame_slot;
  std::vector<size_t> frame_index;
  for (const FramePairChoice& c : chosen) {
    for (const size_t i : {c.reference, c.target}) {
      if (frame_slot.emplace(i, static_cast<int>(frame_index.size())).second)
        frame_index.push_back(i);
    }
  }
  frames->assign(frame_index.size(), AlignmentFrame());
  std::vector<std::string> load_errors(frame_index.size());
  tbb::parallel_for(size_t{0}, frame_index.size(), [&](size_t s) {
    const int64_t ts = candidates[frame_index[s]];
    (*frames)[s].timestamp = ts;
    (*frames)[s].world_from_vehicle = *traversal.vo->trajectory.At(ts);
    try {
      (*frames)[s].grey =
          LoadUndistortedGrey(traversal.ImagePath(stream, ts), rig.bayer, calib, *rig.camera);
    } catch (const Error& e) {
      load_errors[s] = e.what();
    }
  });
  for (const FramePairChoice& c : chosen) {
    const int j = frame_slot[c.reference], k = frame_slot[c.target];
    bool ok = true;
    for (const int s : {j, k}) {
      if (!load_errors[s].empty()) {
        LogWarning("calibrate: frame ", (*frames)[s].timestamp, " skipped: ", load_errors[s]);
        ok = false;
      }
    }
    if (!ok) continue;
    pairs->push_back({j, k});
    result->pairs.emplace_back((*frames)[j].timestamp, (*frames)[k].timestamp);
  }
  // The aligner checks every frame's size, so give the unusable ones a blank image.
  for (auto& frame : *frames) {
    if (frame.grey.empty())
      frame.grey = cv::Mat::zeros(rig.camera->height(), rig.camera->width(), CV_32FC1);
  }
}

AlignmentCamera MakeAlignmentCamera(const Rig& rig, const Calibration& calib) {
  AlignmentCamera camera;
  camera.K = rig.camera->K();
  camera.image_from_camera = rig.camera->image_from_camera();
  camera.vehicle_from_camera = calib.VehicleFromCamera();
  camera.width = rig.camera->width();
  camera.height = rig.camera->height();
  camera.usable_mask = UsableMask(rig);
  return camera;
}

// The alignment's options: threads, yaw, and pyramid levels down to an
// image about 80 pixels wide unless given.
PhotometricOptions ResolvePhotometric(const CalibrateOptions& options, const CameraModel& camera) {
  PhotometricOptions photometric = options.photometric;
  photometric.threads = options.threads > 0 ? options.threads : GetThreadCount();
  photometric.estimate_yaw = options.estimate_yaw;
  if (options.pyramid_levels > 0) {
    photometric.pyramid_levels = options.pyramid_levels;
  } else {
    photometric.pyramid_levels = 1;
    while (photometric.pyramid_levels < 6 && (camera.width() >> photometric.pyramid_levels) >= 80) {
      ++photometric.pyramid_levels;
    }
  }
  photometric.finest_level = std::min(photometric.finest_level, photometric.pyramid_levels - 1);
  return photometric;
}

// The calibration with the fitted plane (and yaw), rounded for the file.
Calibration RefinedCalibration(const Calibration& calib, const PhotometricResult& a,
                               const CalibrateOptions& options) {
  Calibration refined = calib;
  refined.road_plane.height = RoundTo(a.final.plane.height, 1e-6);
  refined.road_plane.pitch = RoundTo(a.final.plane.pitch, 1e-8);
  refined.road_plane.roll = RoundTo(a.final.plane.roll, 1e-8);
  if (options.estimate_yaw) {
    refined.vehicle_from_camera[5] =
        RoundTo(refined.vehicle_from_camera[5] + a.final.yaw_offset, 1e-8);
  }
  MakePathsAbsoluteIfMoved(&refined, options.output);
  refined.Validate();
  return refined;
}

// The comment at the top of the refined calibration file.
std::string RefinedComment(const CalibrateOptions& options, const CalibrateResult& result,
                           const std::string& camera) {
  const PhotometricResult& a = result.alignment;
  std::ostringstream comment;
  comment << "Refined by bipm calibrate (photometric road-plane alignment, Ceres)\n"
          << "traversal: " << PathString(options.traversal) << "\n"
          << "initial calibration: " << PathString(options.calibration) << "\n"
          << "frames: " << result.pairs.size() << " pairs of " << camera << " between "
          << result.pairs.front().first << " and " << result.pairs.back().second << "\n"
          << "cost: initial " << Fixed(a.initial_cost, 6) << ", final " << Fixed(a.final_cost, 6)
          << " (" << a.num_residuals << " road pixels; rms grey " << Fixed(a.initial_rms, 5)
          << " -> " << Fixed(a.final_rms, 5) << ")\n"
          << "initial plane: height " << Fixed(a.initial.plane.height, 4) << " m, pitch "
          << Fixed(a.initial.plane.pitch / kDeg, 4) << " deg, roll "
          << Fixed(a.initial.plane.roll / kDeg, 4) << " deg\n"
          << "std dev: height " << Fixed(a.stddev[0], 6) << " m, pitch "
          << Fixed(a.stddev[1] / kDeg, 5) << " deg, roll " << Fixed(a.stddev[2] / kDeg, 5)
          << " deg";
  if (options.estimate_yaw) {
    comment << ", yaw offset " << Fixed(a.stddev[3] / kDeg, 5) << " deg (estimated "
            << Fixed(a.final.yaw_offset / kDeg, 5)
            << " deg, added to camera.vehicle_from_camera yaw)";
  }
  comment << "\nreport: " << options.ReportPath().filename().string();
  return comment.str();
}

// The middle pair: before (initial plane) | after (refined plane), as PNG.
void WriteOverlay(const std::vector<AlignmentFrame>& frames, const std::vector<FramePair>& pairs,
                  const CameraModel& camera, const CalibrateOptions& options,
                  CalibrateResult* result) {
  const Calibration& calib = result->initial;
  const FramePair& pair = pairs[pairs.size() / 2];
  const AlignmentFrame& fj = frames[pair.reference];
  const AlignmentFrame& fk = frames[pair.target];
  const Pose k_from_j = fk.world_from_vehicle.inverse() * fj.world_from_vehicle;
  const cv::Mat before = AlignmentOverlayPanel(fj.grey, fk.grey, camera, calib.VehicleFromCamera(),
                                               calib.road_plane, calib.grid, k_from_j, "before");
  const cv::Mat after =
      AlignmentOverlayPanel(fj.grey, fk.grey, camera, result->refined.VehicleFromCamera(),
                            result->refined.road_plane, calib.grid, k_from_j, "after");
  cv::Mat both;
  cv::hconcat(
      std::vector<cv::Mat>{before, cv::Mat(before.rows, 4, CV_8UC3, cv::Scalar(255, 255, 255)),
                           after},
      both);
  std::vector<uint8_t> png;
  BIPM_CHECK(cv::imencode(".png", both, png), "calibrate: cannot encode the overlay image");
  result->overlay = options.OverlayPath();
  WriteFileAtomic(result->overlay, png.data(), png.size());
}

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

CalibrateResult Calibrate(const CalibrateOptions& options_in) {
  const auto start_time = std::chrono::steady_clock::now();
  options_in.Validate();
  CalibrateOptions options = options_in;
  CalibrateResult result;
  result.initial = LoadCalibration(options.calibration);
  const Calibration& calib = result.initial;

  OpenTraversalOptions open_options;
  open_options.read_ins = false;
  open_options.read_gps = false;
  const Traversal traversal = OpenTraversal(options.traversal, open_options);
  BIPM_CHECK(traversal.vo && !traversal.vo->trajectory.empty(),
             "calibrate: ", traversal.root.string(),
             " has no usable vo/vo.csv; the ego-motion is needed to determine the road plane");
  const CameraStream& stream = traversal.RequireCamera(calib.camera_dir);
  const std::vector<int64_t> candidates =
      CandidateFrames(stream, *traversal.vo, options, calib.camera_dir);
  const std::vector<FramePairChoice> chosen = ChoosePairs(candidates, *traversal.vo, options);

  const Rig rig = OpenRig(calib, traversal.root, options.models_dir);
  std::vector<AlignmentFrame> frames;
  std::vector<FramePair> pairs;
  LoadPairs(chosen, candidates, traversal, stream, calib, rig, &frames, &pairs, &result);
  LogInfo("calibrate: ", pairs.size(), " frame pairs (", frames.size(), " images) from ",
          candidates.size(), " frames of ", calib.camera_dir, "; opened and loaded in ",
          Fixed(SecondsSince(start_time), 2), " s");

  options.photometric = ResolvePhotometric(options, *rig.camera);
  options.pyramid_levels = options.photometric.pyramid_levels;  // recorded as used
  PlaneParameters initial;
  initial.plane = calib.road_plane;
  result.alignment =
      AlignRoadPlane(frames, pairs, MakeAlignmentCamera(rig, calib), initial, options.photometric);
  const PhotometricResult& a = result.alignment;
  LogInfo("calibrate: alignment took ", Fixed(a.seconds, 2), " s");
  if (!a.success) {
    throw Error(Concat("calibrate: ", a.failure, "; no file written"));
  }
  result.refined = RefinedCalibration(calib, a, options);

  result.options = options;
  result.output = options.output;
  result.report = options.ReportPath();
  if (options.write_overlay) WriteOverlay(frames, pairs, *rig.camera, options, &result);
  WriteFileAtomic(result.report, CalibrateReportYaml(options, result));
  SaveCalibration(options.output, result.refined,
                  RefinedComment(options, result, calib.camera_dir));
  result.seconds = SecondsSince(start_time);
  LogInfo("calibrate: height ", Fixed(a.initial.plane.height, 4), " -> ",
          Fixed(a.final.plane.height, 4), " m, pitch ", Fixed(a.initial.plane.pitch / kDeg, 3),
          " -> ", Fixed(a.final.plane.pitch / kDeg, 3), " deg, roll ",
          Fixed(a.initial.plane.roll / kDeg, 3), " -> ", Fixed(a.final.plane.roll / kDeg, 3),
          " deg; wrote ", options.output.string(), " in ", Fixed(result.seconds, 2), " s");
  return result;
}

}  // namespace bipm
