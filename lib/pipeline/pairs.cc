#include "pipeline/pairs.h"

#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <sstream>

#include "bev/calibration.h"
#include "bev/homography.h"
#include "bev/label_builder.h"
#include "bev/rig.h"
#include "bev/sampler.h"
#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "dataset/dataset_writer.h"
#include "dataset/manifest_select.h"
#include "dataset/splits.h"
#include "pipeline/frame_cache.h"
#include "pipeline/pairs_ground_truth.h"
#include "pipeline/pairs_shards.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"

namespace bipm {

int DefaultFrontSize(int crop_size) { return std::max(16, (crop_size / 2) / 16 * 16); }

unsigned ParsePairsOutputs(const std::string& text) {
  unsigned outputs = 0;
  for (const std::string& field : SplitString(text, ',')) {
    const std::string name = Trim(field);
    int k = 0;
    while (k < kPairsOutputCount && name != kPairsOutputNames[k]) ++k;
    if (k == kPairsOutputCount) {
      std::string valid;
      for (const char* n : kPairsOutputNames) valid += std::string(valid.empty() ? "" : ",") + n;
      throw Error(Concat("unknown output '", name, "' (valid: ", valid, ")"));
    }
    outputs |= 1u << k;
  }
  BIPM_CHECK(outputs != 0, "no output named (valid: A,B,ipm,mask,provenance,gt,gtmark,gtfree)");
  return outputs;
}

void PairsOptions::Validate() const {
  BIPM_CHECK(!traversals.empty() || !list_file.empty(),
             "pairs: no traversal given (TRAVERSAL... or --list FILE --root DIR)");
  BIPM_CHECK(list_file.empty() == root.empty(), "pairs: --list and --root go together");
  BIPM_CHECK(!calibration.empty(), "pairs: --calib FILE is required");
  BIPM_CHECK(!out.empty(), "pairs: --out DATASET is required");
  ValidateFields(*this, "pairs");
  shard.Validate("pairs");
}

// The refinement's fields change no byte unless the views are refined: under
// --poses vo or ins they are hashed at their defaults, so tuning one does not
// regenerate a dataset built without refinement.
std::string PairsOptions::ItemDescribe() const {
  if (poses == "refined") return "pairs-v2;" + FieldsDescribe(*this);
  PairsOptions hashed = *this;
  hashed.refine = PoseRefineOptions{};
  return "pairs-v2;" + FieldsDescribe(hashed);
}

std::string PairsOptions::ToYaml() const { return FieldsToYaml(*this); }

std::string PairsSummary::ToString() const {
  std::ostringstream out;
  if (shard.enabled()) {
    out << "pairs shard " << shard.ToString() << ": labels [" << shard_begin << ", "
        << shard_begin + items << ") of " << total_items << "\n";
  }
  out << "pairs: " << items << " labels: " << written << " written (" << regenerated
      << " regenerated), " << kept << " kept, " << skipped << " skipped";
  for (const auto& [reason, count] : skipped_by_reason)
    out << "\n  skipped " << count << ": " << reason;
  for (const auto& [split, count] : pairs_by_split)
    out << "\n  " << split << ": " << count << " pairs";
  if (removed_stale > 0) out << "\n  removed " << removed_stale << " stale items";
  char time[64];
  std::snprintf(time, sizeof(time), "%.2f", seconds);
  out << "\n  frames decoded " << frames_decoded << ", unreadable " << frames_failed
      << ", cache peak " << cache_peak << " frames; " << time << " s";
  if (build_seconds > 0) {
    std::snprintf(time, sizeof(time), " (%.2f s before the workers, %.2f s after)", setup_seconds,
                  finish_seconds);
    out << time;
  }
  if (refine_views + refine_fallbacks > 0) {
    std::snprintf(time, sizeof(time), "%.4f", refine_max_shift);
    out << "\n  pose refinement: " << refine_views << " views aligned, " << refine_followed
        << " between them placed by the chain, " << refine_fallbacks - refine_dropped
        << " kept VO, " << refine_dropped << " left out (VO beyond the bound); largest shift "
        << time << " m; " << refine_windows_kept_vo
        << " labels kept VO (no significant correction)";
  }
  if (source_compared > 0) {
    char figures[128];
    std::snprintf(figures, sizeof(figures), "up to %.3f m apart, path length ratio %.4f..%.4f",
                  source_gap_max_m, source_scale_min, source_scale_max);
    out << "\n  the other pose source (INS for VO, VO for INS) over " << source_compared
        << " label windows: " << figures;
  }
  if (!phase_seconds.empty()) {
    out << "\n  seconds per step (all workers):";
    for (const auto& [step, seconds] : phase_seconds) {
      std::snprintf(time, sizeof(time), "%.3f", seconds);
      out << " " << step << " " << time << ";";
    }
  }
  return out.str();
}

namespace {

constexpr const char* kReasonNoPose = "no VO pose at the label frame";
constexpr const char* kReasonVoBreak = "label frame inside a VO chain break";
constexpr const char* kReasonOriginUnreadable = "label frame unreadable";
constexpr const char* kReasonCoverage = "coverage below --min-coverage";

struct Candidate {
  int frame_index;
  Pose vehicle_j_from_vehicle_i;
};

struct TraversalContext {
  std::string name;
  fs::path root;
  Traversal traversal;
  const CameraStream* stream = nullptr;
  BayerPattern bayer = BayerPattern::kGBRG;
  std::shared_ptr<CameraModel> camera;
  std::unique_ptr<BevMapper> mapper;
  std::unique_ptr<BevMapper> refine_mapper;  // the coarse grid of pose refinement (--poses refined)
  std::unique_ptr<GroundTruthSource> ground_truth;  // synthetic traversals only
};

struct Item {
  int traversal = 0;
  int frame_index = 0;
  int64_t timestamp = 0;
  std::string id;
  std::vector<Candidate> candidates;
  std::string plan_skip;  // reason found while planning
  PairRecord record;      // filled as far as planning allows
  enum class Action { kKeep, kGenerate, kRegenerate } action = Action::kGenerate;
  std::string why;  // for regenerate
  std::optional<PairRecord> stored;
};

// The steps of PairsSummary::phase_seconds.
enum Phase {
  kDecode,
  kPyramid,
  kIpmBaseline,
  kFrontImage,
  kRefine,
  kLabel,
  kGroundTruth,
  kWrite,
  kPhases
};
constexpr const char* kPhaseNames[kPhases] = {"decode",       "pyramid",     "ipm baseline",
                                              "front image",  "pose refine", "label",
                                              "ground truth", "png + write"};

// Adds the time from its construction to its destruction to a phase total.
class PhaseTimer {
 public:
  explicit PhaseTimer(std::atomic<int64_t>* total)
      : total_(total), start_(std::chrono::steady_clock::now()) {}
  ~PhaseTimer() {
    *total_ += std::chrono::duration_cast<std::chrono::nanoseconds>(
                   std::chrono::steady_clock::now() - start_)
                   .count();
  }
  PhaseTimer(const PhaseTimer&) = delete;
  PhaseTimer& operator=(const PhaseTimer&) = delete;

 private:
  std::atomic<int64_t>* total_;
  std::chrono::steady_clock::time_point start_;
};

struct DecodedFrame {
  cv::Mat bgr;
  RawPyramid pyramid;
  std::string error;  // non-empty when the frame could not be read
};

std::string SanitizeName(const std::string& name) {
  std::string out;
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '_' || c == '.';
    out += ok ? c : '_';
  }
  return out.empty() ? "traversal" : out;
}

std::string TraversalName(const fs::path& root) {
  fs::path clean = root.lexically_normal();
  if (clean.filename().empty()) clean = clean.parent_path();
  return SanitizeName(clean.filename().string());
}

std::string FormatDouble(double value) {
  char buffer[40];
  std::snprintf(buffer, sizeof(buffer), "%.9g", value);
  return buffer;
}

// Latitude/longitude at t from INS rows (linear between rows); false when t is
// more than a second outside them.
bool InsPosition(const InsData& ins, int64_t t, double* latitude, double* longitude) {
  if (ins.rows.empty()) return false;
  const auto& rows = ins.rows;
  auto it = std::lower_bound(rows.begin(), rows.end(), t,
                             [](const InsRow& row, int64_t time) { return row.timestamp < time; });
  constexpr int64_t kSlack = 1000000;
  if (it == rows.end()) {
    if (t - rows.back().timestamp > kSlack) return false;
    *latitude = rows.back().latitude;
    *longitude = rows.back().longitude;
    return true;
  }
  if (it == rows.begin()) {
    if (it->timestamp - t > kSlack) return false;
    *latitude = it->latitude;
    *longitude = it->longitude;
    return true;
  }
  const InsRow& b = *it;
  const InsRow& a = *(it - 1);
  const double f =
      static_cast<double>(t - a.timestamp) / static_cast<double>(b.timestamp - a.timestamp);
  *latitude = a.latitude + f * (b.latitude - a.latitude);
  *longitude = a.longitude + f * (b.longitude - a.longitude);
  return true;
}

// Whether frame j (vehicle_j_from_vehicle_i) sees any cell of grid i: a
// lattice of every 8th row and column (the far row and the last column
// included) mapped with the mapper's own rules (depth, lens, image, ego mask).
bool SeesGrid(const BevMapper& mapper, const Pose& vehicle_j_from_vehicle_i) {
  const BevGrid& grid = mapper.grid();
  const Eigen::Matrix3d image_from_bev =
      ImageJFromBevI(mapper.camera(), mapper.vehicle_from_camera(), mapper.plane(), grid,
                     vehicle_j_from_vehicle_i);
  const bool above =
      CameraAbovePlane(mapper.vehicle_from_camera(), mapper.plane(), vehicle_j_from_vehicle_i);
  constexpr int kStep = 8;
  const int rows = grid.rows(), cols = grid.cols();
  std::vector<float> x(cols), y(cols);
  for (int r = 0; r < rows; r += kStep) {
    int a = 0, b = 0;
    if (!mapper.RowColumnRange(image_from_bev, above, r, &a, &b)) continue;
    mapper.MapRow(image_from_bev, above, r, a, b, x.data(), y.data(), nullptr);
    for (int c = a; c < b; ++c) {
      if (c % kStep != 0 && c != cols - 1) continue;
      if (mapper.RawPointVisible(x[c], y[c])) return true;
    }
  }
  return false;
}

// The candidate frames of label frame i: forward in time until no later frame
// can improve any cell (frame j sees no cell of grid i any more, or its camera
// has passed the far edge), the VO chain breaks, or a limit of the options is
// reached.
std::vector<Candidate> SelectCandidates(const TraversalContext& context, int i,
                                        const Calibration& calib, const PairsOptions& options) {
  std::vector<Candidate> candidates;
  const auto& timestamps = context.stream->timestamps;
  const VoData& vo = *context.traversal.vo;
  const int64_t t_i = timestamps[i];
  const Pose road_from_vehicle = calib.road_plane.RoadFromVehicle();
  const Pose vehicle_from_camera = calib.VehicleFromCamera();
  const int64_t budget = options.max_seconds > 0 ? static_cast<int64_t>(options.max_seconds * 1e6)
                                                 : std::numeric_limits<int64_t>::max();
  // A decoded frame: BGR level 0 plus its mip levels (a third more).
  const double frame_mib = 4.0 * calib.image_width * calib.image_height / (1024.0 * 1024.0);
  const size_t memory_cap =
      options.window_memory_mib > 0
          ? static_cast<size_t>(std::max(1.0, options.window_memory_mib / frame_mib))
          : std::numeric_limits<size_t>::max();
  const size_t frame_cap = options.max_frames > 0 ? static_cast<size_t>(options.max_frames)
                                                  : std::numeric_limits<size_t>::max();
  Pose last_accepted = Pose::Identity();
  int64_t last_time = t_i;
  const int64_t interval = options.min_interval > 0
                               ? static_cast<int64_t>(options.min_interval * 1e6)
                               : std::numeric_limits<int64_t>::max();
  for (size_t j = i; j < timestamps.size(); ++j) {
    const int64_t t_j = timestamps[j];
    if (t_j - t_i > budget) break;
    if (static_cast<int>(j) - i >= kNoProvenance) break;
    if (!vo.Continuous(t_i, t_j)) break;
    std::optional<Pose> i_from_j = options.poses == "ins"
                                       ? context.traversal.ins->trajectory.Relative(t_i, t_j)
                                       : vo.trajectory.Relative(t_i, t_j);
    if (!i_from_j) break;
    if (options.pose_model == "planar") i_from_j = PlanarMotion(*i_from_j, calib.road_plane);
    const Eigen::Vector3d camera_in_road =
        road_from_vehicle * (*i_from_j * vehicle_from_camera).translation();
    if (camera_in_road.x() > calib.grid.x_max) break;  // nothing of grid i ahead any more
    if (static_cast<int>(j) != i) {
      const Pose step = last_accepted.inverse() * *i_from_j;
      const bool moved = step.translation().norm() >= options.min_motion ||
                         Eigen::AngleAxisd(step.linear()).angle() >= options.min_rotation;
      if (!moved && t_j - last_time < interval) continue;
      // Driving on, a grid that has left the image does not come back.
      if (!SeesGrid(*context.mapper, i_from_j->inverse())) break;
    }
    candidates.push_back({static_cast<int>(j), i_from_j->inverse()});
    last_accepted = *i_from_j;
    last_time = t_j;
    if (candidates.size() >= std::min(frame_cap, memory_cap)) break;
  }
  return candidates;
}

// How the pose source not used (INS for vo/refined, VO for ins) disagrees
// with the used one over a label's candidates (PairRecord::source_gap_m).
void ComparePoseSources(const TraversalContext& context, int64_t t_i,
                        const std::vector<Candidate>& candidates, const std::string& poses,
                        PairRecord* record) {
  const Trajectory* other = nullptr;
  if (poses == "ins") {
    if (context.traversal.vo) other = &context.traversal.vo->trajectory;
  } else if (context.traversal.ins && !context.traversal.ins->trajectory.empty()) {
    other = &context.traversal.ins->trajectory;
  }
  if (other == nullptr || candidates.size() < 2) return;
  double gap = 0.0, used_length = 0.0, other_length = 0.0;
  for (const Candidate& c : candidates) {
    const std::optional<Pose> i_from_j =
        other->Relative(t_i, context.stream->timestamps[c.frame_index]);
    if (!i_from_j) return;  // the other source does not cover the window
    const Eigen::Vector3d used = c.vehicle_j_from_vehicle_i.inverse().translation();
    gap = std::max(gap, (used - i_from_j->translation()).norm());
    used_length = used.norm();
    other_length = i_from_j->translation().norm();
  }
  record->source_gap_m = gap;
  record->source_scale = used_length > 1e-6 ? other_length / used_length : 0.0;
}

std::string PoseText(const Pose& pose) {
  std::string text;
  const auto xyzrpy = XyzRpyFromPose(pose);
  for (double v : xyzrpy) {
    char buffer[32];
    std::snprintf(buffer, sizeof(buffer), "%.6f,", v);
    text += buffer;
  }
  return text;
}

// The A image geometry: undistorted crop, then resize.
struct FrontGeometry {
  cv::Rect crop;
  cv::Size size;
  Eigen::Matrix3d a_from_undistorted;
};

FrontGeometry MakeFrontGeometry(const PairsOptions& options, int width, int height) {
  FrontGeometry g;
  const auto& [crop_x, crop_y, crop_w, crop_h] = options.crop;
  const int crop_width = crop_w > 0 ? crop_w : width - crop_x;
  const int crop_height = crop_h > 0 ? crop_h : height - crop_y;
  g.crop = cv::Rect(crop_x, crop_y, crop_width, crop_height);
  BIPM_CHECK(crop_width > 0 && crop_height > 0 && g.crop.x + crop_width <= width &&
                 g.crop.y + crop_height <= height,
             "pairs: crop ", g.crop.x, ",", g.crop.y, " ", crop_width, "x", crop_height,
             " does not fit the ", width, "x", height, " image");
  g.size = cv::Size(options.a_size[0] > 0 ? options.a_size[0] : DefaultFrontSize(crop_width),
                    options.a_size[1] > 0 ? options.a_size[1] : DefaultFrontSize(crop_height));
  const double sx = static_cast<double>(g.size.width) / crop_width;
  const double sy = static_cast<double>(g.size.height) / crop_height;
  // Pixel centres: a = (u - crop_x + 0.5) * s - 0.5.
  g.a_from_undistorted << sx, 0, sx * (0.5 - g.crop.x) - 0.5,  //
      0, sy, sy * (0.5 - g.crop.y) - 0.5,                      //
      0, 0, 1;
  return g;
}

cv::Mat MakeFrontImage(const CameraModel& camera, const cv::Mat& raw, const FrontGeometry& g) {
  const cv::Mat undistorted = camera.Undistort(raw);
  cv::Mat front;
  cv::resize(undistorted(g.crop), front, g.size, 0, 0, cv::INTER_AREA);
  return front;
}

std::string MatrixYaml(const Eigen::Matrix3d& m) {
  std::string text = "[";
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) text += (r + c ? ", " : "") + FormatDouble(m(r, c));
  return text + "]";
}

constexpr unsigned kGroundTruthOutputs = kOutputGt | kOutputGtMark | kOutputGtFree;

// "<split>_<folder>/<id>.png" of output k (kPairsOutputNames).
std::string OutputPath(const std::string& split, int k, const std::string& id) {
  return split + "_" + kPairsOutputNames[k] + "/" + id + ".png";
}

// Position of a dataset-relative item file in the folder order (unknown
// folders last), so that a record lists its files in one order however they
// were written.
int OutputRank(const std::string& file, const std::string& split) {
  const std::string prefix = split + "_";
  const size_t slash = file.find('/');
  if (file.compare(0, prefix.size(), prefix) == 0 && slash != std::string::npos) {
    const std::string folder = file.substr(prefix.size(), slash - prefix.size());
    for (int k = 0; k < kPairsOutputCount; ++k)
      if (folder == kPairsOutputNames[k]) return k;
  }
  return kPairsOutputCount;
}

class PairsRun {
 public:
  explicit PairsRun(const PairsOptions& options) : options_(options) {}

  PairsSummary Run();

 private:
  void Prepare();
  std::unique_ptr<DatasetWriter> OpenWriter() const;
  void CountDecisions();
  void MakeCache();
  void CountWritten();
  void CountWork();
  void OpenTraversals();
  void Plan();
  void Decide(DatasetWriter* writer);
  void Build(const DatasetWriter& writer);
  void ProcessItem(Item* item, const DatasetWriter& writer);
  // Steps of ProcessItem. The decoded candidates as the label builder's
  // views; false when the origin frame is unreadable (missing counts the
  // other unreadable ones).
  bool GatherViews(const Item& item, const std::vector<int64_t>& keys,
                   std::vector<std::shared_ptr<const DecodedFrame>>* frames,
                   std::vector<LabelCandidate>* views, int* missing);
  // Frame i's own homography IPM and front image, where wanted.
  void Baselines(const Item& item, const DecodedFrame& origin, unsigned wanted, cv::Mat* ipm,
                 cv::Mat* front) const;
  // --poses refined: the views' poses refined, the statistics into record.
  void RefinePoses(const Item& item, std::vector<LabelCandidate>* views, PairRecord* record) const;
  // One output image (skipped unless wanted), listed in record.
  void WriteOutput(const DatasetWriter& writer, const Item& item, unsigned wanted, unsigned output,
                   const cv::Mat& image, PairRecord* record) const;
  void WriteGroundTruth(const DatasetWriter& writer, const Item& item, unsigned wanted,
                        PairRecord* record) const;
  std::shared_ptr<const DecodedFrame> Decode(int64_t key) const;
  // The outputs an item of this traversal gets: --outputs, less provenance
  // under --no-provenance and the ground truth where there is none.
  unsigned WantedOutputs(const TraversalContext& context) const;
  void Finish(DatasetWriter* writer);
  std::string DatasetYamlTemplate() const;
  static int64_t Key(int traversal, int frame) {
    return (static_cast<int64_t>(traversal) << 40) | frame;
  }

  PairsOptions options_;
  unsigned outputs_ = 0;  // ParsePairsOutputs(options_.outputs)
  Calibration calib_;
  std::string calib_hash_;
  std::string item_options_;
  std::vector<SplitFraction> splits_;
  std::vector<TraversalContext> contexts_;
  std::vector<Item> items_;
  std::unique_ptr<FrameCache<DecodedFrame>> cache_;
  FrontGeometry front_;
  std::string list_hash_;
  std::string dataset_yaml_template_;
  std::string work_list_digest_;
  mutable std::atomic<int64_t> frames_failed_{0};
  mutable std::array<std::atomic<int64_t>, kPhases> phase_ns_{};
  PairsSummary summary_;
};

void PairsRun::OpenTraversals() {
  std::vector<fs::path> roots = options_.traversals;
  if (!options_.list_file.empty()) {
    for (const auto& path : ResolveTraversalList(options_.list_file, options_.root, &list_hash_))
      roots.push_back(path);
  }
  std::set<std::string> names;
  for (const auto& root : roots) {
    TraversalContext context;
    context.root = root;
    context.name = TraversalName(root);
    BIPM_CHECK(names.insert(context.name).second, "pairs: two traversals are named '", context.name,
               "'; item ids would collide");
    // INS rows are the INS's poses; the vehicle's need its extrinsics.
    OpenTraversalOptions open_options;
    open_options.extrinsics_dir = options_.extrinsics_dir;
    std::error_code ec;
    if (open_options.extrinsics_dir.empty() &&
        fs::is_regular_file(root / "extrinsics" / "ins.txt", ec))
      open_options.extrinsics_dir = root / "extrinsics";
    context.traversal = OpenTraversal(root, open_options);
    for (const auto& problem : context.traversal.problems)
      LogWarning(context.name, ": ", problem.ToString());
    context.stream = &context.traversal.RequireCamera(calib_.camera_dir);
    BIPM_CHECK(context.traversal.vo.has_value() && !context.traversal.vo->trajectory.empty(),
               "pairs: traversal ", root.string(), " has no usable vo/vo.csv");
    const Rig rig = OpenRig(calib_, root, options_.models_dir);
    context.bayer = rig.bayer;
    context.camera = rig.camera;
    context.mapper = rig.Mapper(calib_, calib_.grid, options_.sampling);
    if (options_.poses == "ins") {
      BIPM_CHECK(context.traversal.ins.has_value() && !context.traversal.ins->trajectory.empty(),
                 "pairs: --poses ins but traversal ", root.string(), " has no usable gps/ins.csv");
    }
    if (options_.poses == "refined") {
      context.refine_mapper =
          rig.Mapper(calib_, RefineGrid(calib_.grid, options_.refine), options_.sampling);
    }
    if (options_.write_ground_truth && (outputs_ & kGroundTruthOutputs) != 0) {
      try {
        context.ground_truth = OpenGroundTruth(root);
      } catch (const Error& e) {
        LogWarning(context.name, ": ground truth not written: ", e.what());
      }
    }
    contexts_.push_back(std::move(context));
  }
  // Fix the stream pointers after the moves (vectors of cameras moved with them).
  for (auto& context : contexts_)
    context.stream = &context.traversal.RequireCamera(calib_.camera_dir);
}

void PairsRun::Plan() {
  // The whole work list is only counted and digested (cheap); the items of
  // this shard's block are planned in full. Candidates come from the whole
  // camera stream, so a block's last labels read the frames after it.
  uint64_t total = 0;
  for (const TraversalContext& context : contexts_) {
    const uint64_t frames = context.stream->timestamps.size();
    total += (frames + options_.stride - 1) / options_.stride;
  }
  const auto [begin, end] = options_.shard.Range(total);
  summary_.total_items = static_cast<int64_t>(total);
  summary_.shard = options_.shard;
  summary_.shard_begin = static_cast<int64_t>(begin);
  PairsWorkListDigest digest;
  uint64_t position = 0;
  for (size_t t = 0; t < contexts_.size(); ++t) {
    const TraversalContext& context = contexts_[t];
    const auto& timestamps = context.stream->timestamps;
    for (size_t i = 0; i < timestamps.size(); i += options_.stride, ++position) {
      digest.AddId(Concat(context.name, "_", timestamps[i]));
      if (position < begin || position >= end) continue;
      Item item;
      item.traversal = static_cast<int>(t);
      item.frame_index = static_cast<int>(i);
      item.timestamp = timestamps[i];
      item.id = Concat(context.name, "_", item.timestamp);
      const VoData& vo = *context.traversal.vo;
      if (!vo.trajectory.Covers(item.timestamp)) {
        item.plan_skip = kReasonNoPose;
      } else {
        item.candidates = SelectCandidates(context, static_cast<int>(i), calib_, options_);
        // Not even the origin: its pose is interpolated across unknown motion.
        if (item.candidates.empty()) item.plan_skip = kReasonVoBreak;
      }
      PairRecord& r = item.record;
      r.id = item.id;
      r.traversal = context.name;
      r.timestamp = item.timestamp;
      r.frame_index = item.frame_index;
      r.frames_considered = static_cast<int>(item.candidates.size());
      // Location and split.
      TileKey tile;
      double latitude = 0, longitude = 0;
      if (context.traversal.ins &&
          InsPosition(*context.traversal.ins, item.timestamp, &latitude, &longitude)) {
        r.has_position = true;
        r.latitude = latitude;
        r.longitude = longitude;
        tile = UtmTile(latitude, longitude, options_.tile_size);
      } else {
        const auto pose = vo.trajectory.At(
            std::clamp(item.timestamp, vo.trajectory.start_time(), vo.trajectory.end_time()));
        const Eigen::Vector3d p =
            pose ? Eigen::Vector3d(pose->translation()) : Eigen::Vector3d::Zero();
        tile = LocalTile(context.name, p.x(), p.y(), options_.tile_size);
      }
      r.tile = tile.ToString();
      r.split = SplitForTile(tile, splits_, options_.split_seed);
      std::string inputs = Concat(item_options_, "|", calib_hash_, "|", r.traversal, "|",
                                  r.timestamp, "|", r.split, "|", r.tile, "|");
      for (const auto& c : item.candidates) {
        inputs += Concat(context.stream->timestamps[c.frame_index], ":",
                         PoseText(c.vehicle_j_from_vehicle_i), ";");
      }
      r.hash = HashHex(inputs);
      items_.push_back(std::move(item));
    }
  }
  work_list_digest_ = digest.Finish(dataset_yaml_template_);
}

// Whether a stored record lists every output of the set.
bool HasOutputs(const PairRecord& record, unsigned outputs) {
  for (int k = 0; k < kPairsOutputCount; ++k) {
    if ((outputs & (1u << k)) == 0) continue;
    const std::string path = OutputPath(record.split, k, record.id);
    if (std::find(record.files.begin(), record.files.end(), path) == record.files.end())
      return false;
  }
  return true;
}

void PairsRun::Decide(DatasetWriter* writer) {
  auto wanted = [this](const Item& item) { return WantedOutputs(contexts_[item.traversal]); };
  for (Item& item : items_) {
    if (writer == nullptr) {
      item.action = Item::Action::kGenerate;
      continue;
    }
    item.stored = writer->ReadRecord(item.id);
    if (!item.stored) {
      item.action = Item::Action::kGenerate;
    } else if (item.stored->hash != item.record.hash) {
      item.action = Item::Action::kRegenerate;
      item.why = "inputs changed";
    } else if (!writer->FilesPresent(*item.stored)) {
      item.action = Item::Action::kRegenerate;
      item.why = "files missing";
    } else if (item.stored->status == "ok" && !HasOutputs(*item.stored, wanted(item))) {
      // Written with fewer --outputs (or before <split>_gtfree existed).
      item.action = Item::Action::kRegenerate;
      item.why = "outputs missing";
    } else {
      item.action = Item::Action::kKeep;  // more files than wanted are kept
    }
  }
}

unsigned PairsRun::WantedOutputs(const TraversalContext& context) const {
  unsigned wanted = outputs_;
  if (!options_.write_provenance) wanted &= ~static_cast<unsigned>(kOutputProvenance);
  if (!context.ground_truth) wanted &= ~kGroundTruthOutputs;
  return wanted;
}

std::shared_ptr<const DecodedFrame> PairsRun::Decode(int64_t key) const {
  const int t = static_cast<int>(key >> 40);
  const int frame = static_cast<int>(key & ((int64_t{1} << 40) - 1));
  const TraversalContext& context = contexts_[t];
  auto decoded = std::make_shared<DecodedFrame>();
  const fs::path path =
      context.traversal.ImagePath(*context.stream, context.stream->timestamps[frame]);
  try {
    {
      PhaseTimer timer(&phase_ns_[kDecode]);
      decoded->bgr = LoadBayerImage(path, context.bayer, calib_.demosaic, calib_.image_width,
                                    calib_.image_height);
    }
    PhaseTimer timer(&phase_ns_[kPyramid]);
    decoded->pyramid =
        RawPyramid(decoded->bgr, options_.sampling.anti_alias ? options_.sampling.max_levels : 1);
  } catch (const std::exception& e) {
    decoded->error = e.what();
    decoded->bgr.release();
    ++frames_failed_;
    LogWarning("unreadable frame (labels needing it are built without it): ", e.what());
  }
  return decoded;
}

bool PairsRun::GatherViews(const Item& item, const std::vector<int64_t>& keys,
                           std::vector<std::shared_ptr<const DecodedFrame>>* frames,
                           std::vector<LabelCandidate>* views, int* missing) {
  const TraversalContext& context = contexts_[item.traversal];
  // The window's frames no other worker is decoding, decoded first; then
  // every frame, waiting only for those.
  for (int64_t key : keys) cache_->Prefetch(key);
  frames->resize(item.candidates.size());
  for (size_t k = 0; k < item.candidates.size(); ++k) {
    const Candidate& c = item.candidates[k];
    (*frames)[k] = cache_->Get(keys[k]);
    if (!(*frames)[k]->error.empty()) {
      if (k == 0) return false;
      ++*missing;
      continue;
    }
    LabelCandidate view;
    view.frame_offset = c.frame_index - item.frame_index;
    view.time_offset =
        1e-6 * static_cast<double>(context.stream->timestamps[c.frame_index] - item.timestamp);
    view.vehicle_j_from_vehicle_i = c.vehicle_j_from_vehicle_i;
    view.pyramid = &(*frames)[k]->pyramid;
    views->push_back(view);
  }
  return true;
}

void PairsRun::Baselines(const Item& item, const DecodedFrame& origin, unsigned wanted,
                         cv::Mat* ipm, cv::Mat* front) const {
  const TraversalContext& context = contexts_[item.traversal];
  if (wanted & kOutputIpm) {
    PhaseTimer timer(&phase_ns_[kIpmBaseline]);
    BevSamplingMap map;
    cv::Mat bev;
    SampleOptions sample_options;
    sample_options.output_depth = CV_32F;
    context.mapper->MapPair(item.candidates[0].vehicle_j_from_vehicle_i, &map);
    SampleBev(origin.pyramid, map, &bev, sample_options);
    bev.convertTo(*ipm, CV_8UC3);
  }
  if (wanted & kOutputA) {
    PhaseTimer timer(&phase_ns_[kFrontImage]);
    *front = MakeFrontImage(*context.camera, origin.bgr, front_);
  }
}

void PairsRun::RefinePoses(const Item& item, std::vector<LabelCandidate>* views,
                           PairRecord* record) const {
  const TraversalContext& context = contexts_[item.traversal];
  if (!context.refine_mapper) return;
  PhaseTimer timer(&phase_ns_[kRefine]);
  const PoseRefineStats refine = RefineViewPoses(*context.refine_mapper, views, options_.refine);
  record->refine_views = refine.refined;
  record->refine_fallbacks = refine.fallbacks;
  record->refine_dropped = refine.dropped;
  record->refine_followed = refine.followed;
  record->refine_mean_shift = refine.mean_shift;
  record->refine_max_shift = refine.max_shift;
  record->refine_max_yaw_deg = refine.max_yaw * 180.0 / M_PI;
  record->refine_final_cost = refine.mean_final_cost;
  record->refine_significance = std::min(refine.significance, 1e12);  // JSON has no inf
  record->refine_kept_vo = refine.kept_vo;
  if (refine.kept_vo) LogDebug(item.id, ": no correction significant, the window keeps VO");
  for (const ViewCorrection& v : refine.views) {
    if (!v.refined) {
      LogDebug(item.id, ": view +", v.frame_offset,
               v.dropped ? " left out: " : " kept VO: ", v.fallback);
    }
  }
}

void LogBuild(const std::string& id, size_t views, const LabelBuildStats& stats) {
  LogDebug(id, ": ", views, " views, ", stats.cells_mapped, " cells mapped, ", stats.samples,
           " samples, gain lattice step ", stats.lattice_stride, "; photometric fit: vignetting ",
           stats.exposure.b1, " ", stats.exposure.b2, ", haze ", stats.exposure.beta[1],
           "/m, last view gain ",
           stats.exposure.log_gain.empty() ? 0.0 : stats.exposure.log_gain.back()[1], ", ",
           stats.exposure.cells_used, " cells");
}

void PairsRun::WriteOutput(const DatasetWriter& writer, const Item& item, unsigned wanted,
                           unsigned output, const cv::Mat& image, PairRecord* record) const {
  if ((wanted & output) == 0) return;
  int k = 0;
  while ((1u << k) != output) ++k;
  const std::string path = OutputPath(record->split, k, item.id);
  PhaseTimer timer(&phase_ns_[kWrite]);
  writer.WritePng(path, image);
  record->files.push_back(path);
}

void PairsRun::WriteGroundTruth(const DatasetWriter& writer, const Item& item, unsigned wanted,
                                PairRecord* record) const {
  if ((wanted & kGroundTruthOutputs) == 0) return;
  const TraversalContext& context = contexts_[item.traversal];
  cv::Mat gt, marks, free_share;
  {
    PhaseTimer timer(&phase_ns_[kGroundTruth]);
    if (wanted & (kOutputGt | kOutputGtMark))
      context.ground_truth->Render(item.timestamp, calib_, options_.gt_supersample, &gt, &marks);
    if (wanted & kOutputGtFree) {
      std::vector<int64_t> views;  // every candidate, as the label could have used it
      for (const Candidate& c : item.candidates)
        views.push_back(context.stream->timestamps[c.frame_index]);
      context.ground_truth->RenderFreeShare(item.timestamp, views, calib_, &free_share);
    }
  }
  WriteOutput(writer, item, wanted, kOutputGt, gt, record);
  WriteOutput(writer, item, wanted, kOutputGtMark, marks, record);
  WriteOutput(writer, item, wanted, kOutputGtFree, free_share, record);
}

// The stored files not written again: with the same hash they hold these very
// bytes (an item written with other --outputs) and stay listed; with another
// hash they are stale and go, before the record says so.
void KeepStoredFiles(const Item& item, const DatasetWriter& writer, PairRecord* record) {
  if (!item.stored || item.stored->status != "ok") return;
  const bool same_inputs = item.stored->hash == record->hash;
  std::error_code ec;
  for (const auto& file : item.stored->files) {
    if (std::find(record->files.begin(), record->files.end(), file) != record->files.end())
      continue;
    if (same_inputs && fs::is_regular_file(writer.root() / file, ec)) {
      record->files.push_back(file);
    } else {
      fs::remove(writer.root() / file, ec);
    }
  }
  std::stable_sort(record->files.begin(), record->files.end(),
                   [&](const std::string& a, const std::string& b) {
                     return OutputRank(a, record->split) < OutputRank(b, record->split);
                   });
}

void PairsRun::ProcessItem(Item* item, const DatasetWriter& writer) {
  const TraversalContext& context = contexts_[item->traversal];
  PairRecord record = item->record;
  // Every registered use must be released, whatever happens below.
  std::vector<int64_t> keys;
  for (const auto& c : item->candidates) keys.push_back(Key(item->traversal, c.frame_index));
  struct Releaser {
    FrameCache<DecodedFrame>* cache;
    std::vector<int64_t>* keys;
    size_t next = 0;
    void Upto(size_t n) {
      for (; next < n && next < keys->size(); ++next) cache->Release((*keys)[next]);
    }
    ~Releaser() { Upto(keys->size()); }
  } releaser{cache_.get(), &keys};

  if (item->stored && item->stored->split != record.split) writer.Remove(*item->stored);
  const unsigned wanted = WantedOutputs(context);
  auto commit_skip = [&](const std::string& reason) {
    record.status = "skipped";
    record.reason = reason;
    record.files.clear();
    if (item->stored) {  // files of an earlier "ok" are not the skipped item's
      std::error_code ec;
      for (const auto& file : item->stored->files) fs::remove(writer.root() / file, ec);
    }
    writer.Commit(record);
    item->record = ParseRecordJson(FormatRecordJson(record), record.id);
  };
  if (!item->plan_skip.empty()) {
    commit_skip(item->plan_skip);
    return;
  }
  if (item->candidates.empty()) {  // no VO from the label frame on: nothing to stitch
    commit_skip(kReasonCoverage);
    return;
  }
  // All candidate frames at once: the builder samples each cell from the one
  // (or K) views the policy keeps.
  std::vector<std::shared_ptr<const DecodedFrame>> frames;
  std::vector<LabelCandidate> views;
  int missing = 0;
  if (!GatherViews(*item, keys, &frames, &views, &missing)) {
    commit_skip(kReasonOriginUnreadable);
    return;
  }
  cv::Mat ipm, front;  // the baselines: frame i's own homography IPM, its front image
  Baselines(*item, *frames[0], wanted, &ipm, &front);
  record.poses = options_.poses;
  ComparePoseSources(context, item->timestamp, item->candidates, options_.poses, &record);
  RefinePoses(*item, &views, &record);
  LabelBuildStats build_stats;
  StitchResult result;
  {
    PhaseTimer timer(&phase_ns_[kLabel]);
    result = BuildLabel(*context.mapper, views, options_.stitch, &build_stats);
  }
  LogBuild(item->id, views.size(), build_stats);
  frames.clear();
  releaser.Upto(keys.size());
  record.frames_used = result.frames_used;
  record.frames_missing = missing;
  record.coverage = result.coverage_fraction;
  record.mean_density = result.mean_density;
  if (result.coverage_fraction < options_.min_coverage) {
    commit_skip(kReasonCoverage);
    return;
  }
  record.files.clear();
  WriteOutput(writer, *item, wanted, kOutputA, front, &record);
  WriteOutput(writer, *item, wanted, kOutputB, result.label, &record);
  WriteOutput(writer, *item, wanted, kOutputIpm, ipm, &record);
  WriteOutput(writer, *item, wanted, kOutputMask, result.coverage, &record);
  WriteOutput(writer, *item, wanted, kOutputProvenance, result.provenance, &record);
  WriteGroundTruth(writer, *item, wanted, &record);
  KeepStoredFiles(*item, writer, &record);
  record.status = "ok";
  record.reason.clear();
  writer.Commit(record);
  item->record = ParseRecordJson(FormatRecordJson(record), record.id);
}

void PairsRun::Build(const DatasetWriter& writer) {
  std::vector<Item*> work;
  for (Item& item : items_) {
    if (item.action == Item::Action::kKeep) continue;
    work.push_back(&item);
    for (const auto& c : item.candidates) cache_->AddUses(Key(item.traversal, c.frame_index), 1);
  }
  ProgressBar progress("pairs", static_cast<int64_t>(work.size()));
  std::atomic<size_t> next{0};
  std::mutex error_mutex;
  std::string first_error;
  const int threads = std::max(1, GetThreadCount());
  // Workers take the items in order, so the frames in memory are those of
  // the few labels in flight and their future frames.
  auto worker = [&] {
    for (size_t k; (k = next.fetch_add(1)) < work.size();) {
      try {
        tbb::this_task_arena::isolate([&] { ProcessItem(work[k], writer); });
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (first_error.empty()) first_error = Concat(work[k]->id, ": ", e.what());
        next = work.size();  // stop handing out work; finished items are committed
      }
      if (options_.progress) progress.Advance();
    }
  };
  tbb::task_group group;
  for (int t = 0; t < threads; ++t) group.run(worker);
  group.wait();
  if (options_.progress) progress.Finish();
  if (!first_error.empty()) throw Error(Concat("pairs: ", first_error));
}

// dataset.yaml with the split counts as placeholders: the one text every
// shard computes alike, filled from the records by FinalizePairsDataset.
std::string PairsRun::DatasetYamlTemplate() const {
  const BevGrid& grid = calib_.grid;
  const CameraModel& camera = *contexts_.front().camera;
  const Eigen::Matrix3d image_from_bev =
      ImageFromBev(camera, calib_.VehicleFromCamera(), calib_.road_plane, grid);
  Eigen::Matrix3d front_from_bev = front_.a_from_undistorted * image_from_bev;
  Eigen::Matrix3d bev_from_front = front_from_bev.inverse();
  bev_from_front /= bev_from_front(2, 2);
  const Eigen::Matrix3d k_front = front_.a_from_undistorted * camera.K();
  std::ostringstream out;
  out << "# bipm pairs dataset; folders "
         "<split>_{A,B,ipm,mask,provenance[,gt,gtmark,gtfree]}/<id>.png\n"
      << "format: bipm-pairs-1\n"
      << "front_image:\n  width: " << front_.size.width << "\n  height: " << front_.size.height
      << "\n  crop: [" << front_.crop.x << ", " << front_.crop.y << ", " << front_.crop.width
      << ", " << front_.crop.height << "]\n"
      << "camera:\n  dir: " << calib_.camera_dir << "\n  fx: " << FormatDouble(k_front(0, 0))
      << "\n  fy: " << FormatDouble(k_front(1, 1)) << "\n  cx: " << FormatDouble(k_front(0, 2))
      << "\n  cy: " << FormatDouble(k_front(1, 2)) << "\n  raw_width: " << calib_.image_width
      << "\n  raw_height: " << calib_.image_height << "\n  vehicle_from_camera: [";
  for (int k = 0; k < 6; ++k) out << (k ? ", " : "") << FormatDouble(calib_.vehicle_from_camera[k]);
  out << "]\n"
      << "bev:\n  rows: " << grid.rows() << "\n  cols: " << grid.cols()
      << "\n  x_min: " << FormatDouble(grid.x_min) << "\n  x_max: " << FormatDouble(grid.x_max)
      << "\n  y_min: " << FormatDouble(grid.y_min) << "\n  y_max: " << FormatDouble(grid.y_max)
      << "\n  resolution: " << FormatDouble(grid.resolution) << "\n"
      << "road_plane:\n  height: " << FormatDouble(calib_.road_plane.height)
      << "\n  pitch: " << FormatDouble(calib_.road_plane.pitch)
      << "\n  roll: " << FormatDouble(calib_.road_plane.roll) << "\n"
      << "# front-image pixel (u, v, 1) -> BEV pixel (col, row, w), row-major\n"
      << "bev_from_front: " << MatrixYaml(bev_from_front) << "\n"
      << "front_from_bev: " << MatrixYaml(front_from_bev / front_from_bev(2, 2)) << "\n"
      << "splits:\n";
  for (const auto& split : splits_)
    out << "  " << split.name << ": {fraction: " << FormatDouble(split.fraction)
        << ", pairs: " << SplitCountPlaceholder(split.name) << "}\n";
  out << "traversals:\n";
  for (const auto& context : contexts_) out << "  - \"" << JsonEscape(context.name) << "\"\n";
  if (!list_hash_.empty()) out << "traversal_list_hash: " << list_hash_ << "\n";
  out << "calibration_hash: " << calib_hash_ << "\n"
      << "options_hash: " << HashHex(item_options_) << "\n"
      << "options:\n"
      << options_.ToYaml() << "calibration: |\n";
  std::istringstream calib_text(CalibrationToYaml(calib_));
  for (std::string line; std::getline(calib_text, line);) out << "  " << line << "\n";
  return out.str();
}

void PairsRun::Finish(DatasetWriter* writer) {
  std::vector<PairRecord> records;
  for (const Item& item : items_)
    records.push_back(item.action == Item::Action::kKeep ? *item.stored : item.record);
  if (!options_.shard.enabled()) {
    const FinalizeSummary done = FinalizePairsDataset(*writer, records, dataset_yaml_template_);
    summary_.removed_stale = done.removed_stale;
    summary_.skipped = done.skipped;
    summary_.skipped_by_reason = done.skipped_by_reason;
    summary_.pairs_by_split = done.pairs_by_split;
    return;
  }
  for (const auto& r : records) {
    if (r.status == "ok") {
      ++summary_.pairs_by_split[r.split];
    } else {
      ++summary_.skipped;
      ++summary_.skipped_by_reason[r.reason];
    }
  }
  // Written after every item of the block is committed: the shard is done.
  PairsShardRecord shard;
  shard.shard = options_.shard;
  shard.begin = static_cast<uint64_t>(summary_.shard_begin);
  shard.end = shard.begin + items_.size();
  shard.total = static_cast<uint64_t>(summary_.total_items);
  shard.digest = work_list_digest_;
  for (const auto& r : records) shard.items.emplace_back(r.id, r.hash);
  shard.dataset_yaml_template = dataset_yaml_template_;
  writer->WriteText(ShardRecordName(options_.shard), FormatShardRecord(shard));
}

// Everything a run decides before it writes: options, calibration, the
// traversals, the items and what to do with each.
void PairsRun::Prepare() {
  options_.Validate();
  calib_ = LoadCalibration(options_.calibration);
  splits_ = ParseSplits(options_.splits);
  outputs_ = ParsePairsOutputs(options_.outputs);
  item_options_ = options_.ItemDescribe();
  OpenTraversals();
  calib_hash_ = HashHex(CalibrationToYaml(calib_) + "|" + contexts_.front().camera->Describe());
  front_ = MakeFrontGeometry(options_, calib_.image_width, calib_.image_height);
  dataset_yaml_template_ = DatasetYamlTemplate();
  Plan();
  summary_.items = static_cast<int64_t>(items_.size());
}

// The dataset's writer: none for a dry run of a dataset that does not exist
// yet (a dry run reads the items of one that does, and writes nothing).
std::unique_ptr<DatasetWriter> PairsRun::OpenWriter() const {
  if (options_.dry_run) {
    if (!fs::exists(options_.out / ".items")) return nullptr;
    return std::make_unique<DatasetWriter>(options_.out, options_.shard);
  }
  auto writer = std::make_unique<DatasetWriter>(options_.out, options_.shard);
  // Another shard may be writing beside this one: its temporaries are live.
  // `bipm merge` removes those of killed shards.
  if (!options_.shard.enabled()) {
    const int removed = writer->RemoveTemporaries();
    if (removed > 0) LogInfo("removed ", removed, " temporary files of an interrupted run");
  }
  return writer;
}

void PairsRun::CountDecisions() {
  for (const Item& item : items_) {
    if (item.action == Item::Action::kKeep) {
      ++summary_.kept;
    } else if (options_.dry_run) {
      ++summary_.written;
      summary_.plan.push_back(item.action == Item::Action::kGenerate
                                  ? "generate " + item.id
                                  : Concat("regenerate ", item.id, " (", item.why, ")"));
    }
  }
}

void PairsRun::MakeCache() {
  const int threads = std::max(1, GetThreadCount());
  size_t window = 1;
  for (const Item& item : items_) window = std::max(window, item.candidates.size());
  // Two labels' windows (consecutive labels share most frames) and the
  // frames of the labels in flight.
  const size_t capacity = options_.cache_frames > 0 ? static_cast<size_t>(options_.cache_frames)
                                                    : 2 * window + 4 * threads;
  cache_ = std::make_unique<FrameCache<DecodedFrame>>(capacity,
                                                      [this](int64_t key) { return Decode(key); });
}

// Written and regenerated count pairs; skipped labels are in `skipped`.
void PairsRun::CountWritten() {
  for (const Item& item : items_) {
    if (item.action == Item::Action::kKeep || item.record.status != "ok") continue;
    summary_.refine_views += item.record.refine_views;
    summary_.refine_fallbacks += item.record.refine_fallbacks;
    summary_.refine_dropped += item.record.refine_dropped;
    summary_.refine_followed += item.record.refine_followed;
    summary_.refine_windows_kept_vo += item.record.refine_kept_vo ? 1 : 0;
    summary_.refine_max_shift = std::max(summary_.refine_max_shift, item.record.refine_max_shift);
    if (item.record.source_gap_m >= 0.0) {
      const double scale = item.record.source_scale;
      const bool first = summary_.source_compared++ == 0;
      summary_.source_gap_max_m = std::max(summary_.source_gap_max_m, item.record.source_gap_m);
      summary_.source_scale_min = first ? scale : std::min(summary_.source_scale_min, scale);
      summary_.source_scale_max = first ? scale : std::max(summary_.source_scale_max, scale);
    }
    ++summary_.written;
    if (item.action == Item::Action::kRegenerate) ++summary_.regenerated;
  }
}

void PairsRun::CountWork() {
  const FrameCacheStats stats = cache_->stats();
  summary_.frames_decoded = stats.decodes;
  summary_.cache_peak = stats.peak_resident;
  summary_.frames_failed = frames_failed_.load();
  for (int phase = 0; phase < kPhases; ++phase) {
    summary_.phase_seconds[kPhaseNames[phase]] =
        1e-9 * static_cast<double>(phase_ns_[phase].load());
  }
}

PairsSummary PairsRun::Run() {
  const auto start = std::chrono::steady_clock::now();
  const auto seconds = [&start] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  Prepare();
  const std::unique_ptr<DatasetWriter> writer = OpenWriter();
  Decide(writer.get());
  CountDecisions();
  if (options_.dry_run) {
    summary_.seconds = seconds();
    return summary_;
  }
  MakeCache();
  summary_.setup_seconds = seconds();
  Build(*writer);
  summary_.build_seconds = seconds() - summary_.setup_seconds;
  CountWritten();
  Finish(writer.get());
  CountWork();
  summary_.seconds = seconds();
  summary_.finish_seconds = summary_.seconds - summary_.setup_seconds - summary_.build_seconds;
  return summary_;
}

}  // namespace

PairsSummary RunPairs(const PairsOptions& options) { return PairsRun(options).Run(); }

}  // namespace bipm
