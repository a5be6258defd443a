#include "pipeline/ipm.h"

#include <tbb/parallel_for.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <iomanip>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "bev/homography.h"
#include "bev/rig.h"
#include "bev/sampler.h"
#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "pipeline/ipm_bench.h"
#include "pipeline/ipm_shards.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"

namespace bipm {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string HomographyRow(const Eigen::Matrix3d& h) {
  std::ostringstream out;
  out << std::setprecision(17);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out << (i || j ? "," : "") << h(i, j);
  return out.str();
}

std::string Hex(uint64_t value) {
  char buffer[17];
  std::snprintf(buffer, sizeof(buffer), "%016llx", static_cast<unsigned long long>(value));
  return buffer;
}

}  // namespace

void IpmOptions::Validate() const {
  ValidateFields(*this, "ipm");
  BIPM_CHECK(!traversal.empty() || print_only, "ipm: the traversal directory is required");
  BIPM_CHECK(!out.empty() || print_only || bench, "ipm: --out DIR is required");
  BIPM_CHECK(end == 0 || end >= start, "ipm: --end (", end, ") is before --start (", start, ")");
  shard.Validate("ipm");
  BIPM_CHECK(!shard.enabled() || !(print_only || bench),
             "ipm: --shard goes with an output (not --bench or --print-homography alone)");
}

std::string IpmOptions::ToYaml() const { return "options:\n" + FieldsToYaml(*this); }

namespace {

// Every --every-th frame of the camera in [--start, --end].
std::vector<int64_t> SelectFrames(const CameraStream& stream, const IpmOptions& options,
                                  const std::string& camera) {
  std::vector<int64_t> frames;
  int index = 0;
  for (const int64_t ts : stream.timestamps) {
    if (ts < options.start || (options.end != 0 && ts > options.end)) continue;
    if (index++ % options.every == 0) frames.push_back(ts);
  }
  BIPM_CHECK(!frames.empty(), "ipm: no frames of ", camera, " in ", options.traversal.string(),
             " between --start ", options.start, " and --end ", options.end);
  return frames;
}

// The IPM and mask of frames [begin, end), in parallel; errors[i] says why
// frame i was not written (empty when it was).
std::vector<std::string> WriteFrames(const std::vector<int64_t>& frames, size_t begin, size_t end,
                                     const Traversal& traversal, const CameraStream& stream,
                                     const Calibration& calib, BayerPattern pattern,
                                     const BevSamplingMap& map, int levels,
                                     const IpmOptions& options) {
  std::vector<std::string> errors(frames.size());
  std::unique_ptr<ProgressBar> progress;
  if (options.progress) progress = std::make_unique<ProgressBar>("ipm", end - begin);
  tbb::parallel_for(begin, end, [&](size_t i) {
    const int64_t ts = frames[i];
    try {
      const cv::Mat raw = LoadBayerImage(traversal.ImagePath(stream, ts), pattern, calib.demosaic,
                                         calib.image_width, calib.image_height);
      cv::Mat bev;
      SampleBev(RawPyramid(raw, levels), map, &bev);
      WritePngAtomic(options.out / "ipm" / Concat(ts, ".png"), bev);
      WritePngAtomic(options.out / "mask" / Concat(ts, ".png"), map.valid);
    } catch (const Error& e) {
      errors[i] = Concat("frame ", ts, ": ", e.what());
    } catch (const cv::Exception& e) {
      errors[i] = Concat("frame ", ts, ": ", e.what());
    }
    if (progress) progress->Advance();
  });
  if (progress) progress->Finish();
  return errors;
}

// ipm.yaml before the frame count is known (kFramesWrittenPlaceholder).
std::string IpmYamlTemplate(const IpmOptions& options, const IpmSummary& summary,
                            const CameraModel& camera, const Calibration& calib,
                            const std::string& homography_row) {
  std::ostringstream yaml;
  yaml << "# bipm ipm: homography IPM of " << options.traversal.string() << "\n"
       << "# homographies.csv: image_from_bev, 3x3 row-major (OpenCV convention), BEV pixel\n"
       << "# (u = col, v = row, 1) -> UNDISTORTED image pixel; density.png = density * 256.\n"
       << options.ToYaml() << "bev_rows: " << summary.bev_rows << "\nbev_cols: " << summary.bev_cols
       << "\nvalid_cells: " << summary.valid_cells
       << "\nframes_selected: " << summary.frames_selected
       << "\nframes_written: " << kFramesWrittenPlaceholder << "\ncamera_model: \""
       << camera.Describe() << "\"\nimage_from_bev: [" << homography_row << "]\ncalibration:\n";
  std::istringstream calib_lines(CalibrationToYaml(calib));
  std::string line;
  while (std::getline(calib_lines, line)) yaml << "  " << line << "\n";
  return yaml.str();
}

// A shard's record: its block, its rows and a digest of the work list.
void WriteIpmShardRecord(const IpmOptions& options, const std::vector<int64_t>& frames,
                         size_t begin, size_t end, const std::vector<std::string>& rows,
                         const std::string& yaml) {
  IpmShardRecord record;
  record.shard = options.shard;
  record.begin = static_cast<int64_t>(begin);
  record.end = static_cast<int64_t>(end);
  record.total = static_cast<int64_t>(frames.size());
  uint64_t digest = 0xcbf29ce484222325ULL;
  for (const int64_t ts : frames) digest = Fnv1a64(&ts, sizeof(ts), digest);
  record.digest = Hex(Fnv1a64(yaml.data(), yaml.size(), digest));
  record.rows = rows;
  record.yaml_template = yaml;
  CreateDirectories(options.out / kShardsDir);
  WriteFileAtomic(options.out / ShardRecordName(options.shard), FormatIpmShardRecord(record));
}

}  // namespace

IpmSummary RunIpm(const IpmOptions& options) {
  const Clock::time_point run_start = Clock::now();
  options.Validate();
  Calibration calib = LoadCalibration(options.calibration);
  for (const std::string& item : options.overrides) ApplyOverride(&calib, item);
  if (!options.camera.empty()) calib.camera_dir = options.camera;

  IpmSummary summary;
  summary.grid = calib.grid;
  summary.bev_rows = calib.grid.rows();
  summary.bev_cols = calib.grid.cols();
  const Rig rig = OpenRig(calib, options.traversal, options.models_dir);
  summary.image_from_bev =
      ImageFromBev(*rig.camera, rig.vehicle_from_camera, calib.road_plane, calib.grid);
  if (options.print_only) {
    summary.seconds = SecondsSince(run_start);
    return summary;
  }

  const Traversal traversal = OpenTraversal(options.traversal);
  const CameraStream& stream = traversal.RequireCamera(calib.camera_dir);
  const std::vector<int64_t> frames = SelectFrames(stream, options, calib.camera_dir);
  summary.frames_selected = static_cast<int>(frames.size());
  // A shard does a contiguous block of the selected frames.
  const auto [block_begin, block_end] = options.shard.Range(frames.size());
  summary.frames_in_shard = static_cast<int>(block_end - block_begin);

  const Clock::time_point map_start = Clock::now();
  const std::unique_ptr<BevMapper> mapper = rig.Mapper(calib, calib.grid, options.sampling);
  const BevSamplingMap map = mapper->Map();
  summary.map_seconds = SecondsSince(map_start);
  summary.valid_cells = map.valid_count;
  const int levels = options.sampling.anti_alias ? map.levels_needed : 1;

  if (options.bench) {
    IpmBenchSetup setup{rig,       calib,  options.sampling, *mapper,     map,
                        traversal, stream, frames,           block_begin, block_end};
    BenchIpm(setup, &summary);
    summary.seconds = SecondsSince(run_start);
    return summary;
  }

  CreateDirectories(options.out / "ipm");
  CreateDirectories(options.out / "mask");
  // Every shard would write the same density.png; one does, so two machines
  // never write one file at once.
  if (!options.shard.enabled() || options.shard.index == 0) {
    cv::Mat density16;
    map.density.convertTo(density16, CV_16U, 256.0);
    WritePngAtomic(options.out / "density.png", density16);
  }
  const std::vector<std::string> errors = WriteFrames(
      frames, block_begin, block_end, traversal, stream, calib, rig.bayer, map, levels, options);

  std::vector<std::string> rows;
  const std::string row = HomographyRow(summary.image_from_bev);
  for (size_t i = block_begin; i < block_end; ++i) {
    if (errors[i].empty()) {
      rows.push_back(Concat(frames[i], ",", row));
      ++summary.frames_written;
    } else {
      LogWarning("ipm: skipped ", errors[i]);
      summary.failures.push_back(errors[i]);
    }
  }
  const std::string yaml = IpmYamlTemplate(options, summary, *rig.camera, calib, row);
  if (!options.shard.enabled()) {
    FinalizeIpmOutput(options.out, rows, yaml);
  } else {
    WriteIpmShardRecord(options, frames, block_begin, block_end, rows, yaml);
  }
  summary.seconds = SecondsSince(run_start);
  return summary;
}

}  // namespace bipm
