#include "synth/ground_truth.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"
#include "core/files.h"

namespace bipm {
namespace {

// World (x, y) of the true surface below a road-frame point of the grid.
Eigen::Vector2d SurfacePoint(const SynthWorld& world, const Pose& world_from_road, double x,
                             double y) {
  const Eigen::Vector3d p = world_from_road * Eigen::Vector3d(x, y, 0.0);
  if (!world.road().has_slope()) return p.head<2>();
  const Eigen::Vector3d n = world_from_road.linear().col(2);
  double lambda = 0;
  for (int it = 0; it < 20; ++it) {
    const Eigen::Vector3d q = p + lambda * n;
    const double next = (world.SurfaceZ(q.x(), q.y()) - p.z()) / n.z();
    if (std::abs(next - lambda) < 1e-9) break;
    lambda = next;
  }
  return (p + lambda * n).head<2>();
}

void RenderBevLayers(const SynthGroundTruth& gt, size_t frame, const RoadPlane& plane,
                     const BevGrid& grid, int supersample, cv::Mat* bgr, cv::Mat* paint) {
  grid.Validate();
  plane.Validate();
  BIPM_CHECK(supersample >= 1 && supersample <= 16, "GT BEV: supersample must be in [1, 16]");
  BIPM_CHECK(frame < gt.world_from_vehicle.size(), "GT BEV: frame ", frame, " out of range (",
             gt.world_from_vehicle.size(), " frames)");
  const Pose world_from_road = gt.world_from_vehicle[frame] * plane.VehicleFromRoad();
  const SynthWorld& world = gt.scene->world();
  const int rows = grid.rows(), cols = grid.cols(), S = supersample;
  if (bgr) bgr->create(rows, cols, CV_8UC3);
  if (paint) paint->create(rows, cols, CV_8UC1);
  const float footprint = static_cast<float>(grid.resolution);
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 4), [&](const tbb::blocked_range<int>& range) {
    for (int r = range.begin(); r < range.end(); ++r) {
      for (int c = 0; c < cols; ++c) {
        // Texture filtered over the cell once; geometry (edges) per sample, at
        // (s, d) from the cell centre's exact projection and its Jacobian (as
        // the renderer does; second-order error, well under a millimetre).
        const Eigen::Vector2d centre = grid.CellCenter(r, c);
        const Eigen::Vector2d wc = SurfacePoint(world, world_from_road, centre.x(), centre.y());
        const Eigen::Vector2f texture = world.Texture(wc.x(), wc.y(), footprint);
        Eigen::Matrix2d jacobian;
        const Eigen::Vector2d sd_centre = world.road().ToCurvilinear(wc.x(), wc.y(), &jacobian);
        Eigen::Vector2d sd[256];
        Eigen::Vector2d lo(1e30, 1e30), hi(-1e30, -1e30);
        for (int j = 0; j < S; ++j) {
          for (int i = 0; i < S; ++i) {
            const Eigen::Vector2d xy =
                grid.CellCenter(r + (j + 0.5) / S - 0.5, c + (i + 0.5) / S - 0.5);
            const Eigen::Vector2d w = SurfacePoint(world, world_from_road, xy.x(), xy.y());
            Eigen::Vector2d& p = sd[j * S + i];
            p = sd_centre + jacobian * (w - wc);
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
          }
        }
        Eigen::Vector3f sum = Eigen::Vector3f::Zero();
        int painted = 0;
        SurfaceMaterial uniform;
        if (world.UniformMaterial(lo.x(), hi.x(), lo.y(), hi.y(), &uniform)) {
          const GroundSample g = SynthWorld::Compose(uniform, texture);
          sum = g.albedo_bgr * static_cast<float>(S * S);
          painted = g.paint ? S * S : 0;
        } else {
          for (int k = 0; k < S * S; ++k) {
            const GroundSample g =
                SynthWorld::Compose(world.Material(sd[k].x(), sd[k].y()), texture);
            sum += g.albedo_bgr;
            painted += g.paint;
          }
        }
        if (bgr) {
          auto& px = bgr->at<cv::Vec3b>(r, c);
          for (int k = 0; k < 3; ++k) {
            px[k] =
                static_cast<uint8_t>(std::clamp(std::lround(255.0f * sum[k] / (S * S)), 0L, 255L));
          }
        }
        if (paint) paint->at<uint8_t>(r, c) = 2 * painted >= S * S ? 255 : 0;
      }
    }
  });
}

std::string ReadText(const fs::path& path) { return ReadFileToString(path); }

}  // namespace

size_t SynthGroundTruth::FrameOf(int64_t timestamp) const {
  const auto it = std::lower_bound(timestamps.begin(), timestamps.end(), timestamp);
  BIPM_CHECK(it != timestamps.end() && *it == timestamp, "synth ground truth: ", timestamp,
             " is not a frame timestamp of ", traversal_dir.string());
  return static_cast<size_t>(it - timestamps.begin());
}

SynthGroundTruth MakeSynthGroundTruth(const SynthOptions& options) {
  return MakeSynthGroundTruth(std::make_shared<const SynthScene>(options));
}

SynthGroundTruth MakeSynthGroundTruth(std::shared_ptr<const SynthScene> scene) {
  BIPM_CHECK(scene != nullptr, "synth ground truth: no scene");
  SynthGroundTruth gt;
  gt.timestamps = scene->timestamps();
  for (size_t i = 0; i < gt.timestamps.size(); ++i) {
    gt.world_from_vehicle.push_back(scene->FrameWorldFromVehicle(i));
  }
  gt.road_plane = scene->road_plane();
  gt.scene = std::move(scene);
  return gt;
}

SynthGroundTruth LoadSynthGroundTruth(const fs::path& traversal_dir) {
  const fs::path yaml = traversal_dir / "synth.yaml";
  if (!fs::exists(yaml)) {
    throw InputError(yaml.string(), "missing: not a traversal written by `bipm synth`");
  }
  SynthGroundTruth gt = MakeSynthGroundTruth(SynthOptionsFromYaml(ReadText(yaml), yaml.string()));
  gt.traversal_dir = traversal_dir;
  // The poses on disk must match the re-created drive, or synth.yaml was edited.
  const fs::path poses = traversal_dir / "gt" / "poses.csv";
  std::istringstream in(ReadText(poses));
  std::string line;
  std::getline(in, line);
  size_t row = 0;
  int64_t line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    if (Trim(line).empty()) continue;
    const auto fields = SplitString(Trim(line), ',');
    int64_t timestamp;
    double v[6];
    bool ok = fields.size() == 7 && ParseInt64(fields[0], &timestamp);
    for (int i = 0; ok && i < 6; ++i) ok = ParseDouble(fields[1 + i], &v[i]);
    if (!ok)
      throw InputError(poses.string(), line_number, "expected timestamp,x,y,z,roll,pitch,yaw");
    if (row >= gt.timestamps.size() || timestamp != gt.timestamps[row]) {
      throw InputError(poses.string(), line_number, "timestamp does not match synth.yaml's drive");
    }
    const Eigen::Vector3d t = gt.world_from_vehicle[row].translation();
    if ((t - Eigen::Vector3d(v[0], v[1], v[2])).norm() > 1e-4) {
      throw InputError(poses.string(), line_number, "pose does not match synth.yaml's drive");
    }
    ++row;
  }
  if (row != gt.timestamps.size()) {
    throw InputError(poses.string(),
                     Concat("has ", row, " poses, synth.yaml makes ", gt.timestamps.size()));
  }
  return gt;
}

cv::Mat RenderGroundTruthBev(const SynthGroundTruth& gt, size_t frame_index, const RoadPlane& plane,
                             const BevGrid& grid, int supersample) {
  cv::Mat bgr;
  RenderBevLayers(gt, frame_index, plane, grid, supersample, &bgr, nullptr);
  return bgr;
}

cv::Mat RenderGroundTruthMarkingBev(const SynthGroundTruth& gt, size_t frame_index,
                                    const RoadPlane& plane, const BevGrid& grid, int supersample) {
  cv::Mat paint;
  RenderBevLayers(gt, frame_index, plane, grid, supersample, nullptr, &paint);
  return paint;
}

cv::Mat RenderGroundTruthObjectBev(const SynthGroundTruth& gt, size_t frame_index,
                                   const RoadPlane& plane, const BevGrid& grid) {
  grid.Validate();
  BIPM_CHECK(frame_index < gt.world_from_vehicle.size(), "GT BEV: frame out of range");
  const Pose world_from_road = gt.world_from_vehicle[frame_index] * plane.VehicleFromRoad();
  const auto boxes = gt.scene->ObjectsAt(gt.scene->TimeOf(gt.timestamps[frame_index]));
  cv::Mat mask(grid.rows(), grid.cols(), CV_8UC1, cv::Scalar(0));
  for (int r = 0; r < mask.rows; ++r) {
    for (int c = 0; c < mask.cols; ++c) {
      const Eigen::Vector2d xy = grid.CellCenter(r, c);
      const Eigen::Vector3d p = world_from_road * Eigen::Vector3d(xy.x(), xy.y(), 0.0);
      for (const ObjectBox& box : boxes) {
        const Eigen::Vector3d q = box.world_from_object.inverse() * p;
        if (std::abs(q.x()) <= box.half_size.x() && std::abs(q.y()) <= box.half_size.y()) {
          mask.at<uint8_t>(r, c) = 255;
        }
      }
    }
  }
  return mask;
}

namespace {

// An object box seen from one view's camera, with a horizontal wedge from the
// camera that contains every ray that can reach it (a cheap cull before the
// slab test).
struct ViewBox {
  Eigen::Matrix3d object_from_world;
  Eigen::Vector3d origin_in_object;  // camera centre
  Eigen::Vector3d half;              // box [-hx, hx] x [-hy, hy] x [-2 hz, 0]
  bool cull = false;                 // the wedge test applies
  Eigen::Vector2d edge_lo{0, 0}, edge_hi{0, 0};
};

// One view: vehicle_from_world, the camera centre (the vehicle origin) and
// the boxes at its time.
struct FreeShareView {
  Eigen::Matrix3d vehicle_from_world;
  Eigen::Vector3d centre;  // camera centre in the world
  std::vector<ViewBox> boxes;
};

ViewBox MakeViewBox(const ObjectBox& box, const Eigen::Vector3d& centre) {
  ViewBox vb;
  vb.object_from_world = box.world_from_object.linear().transpose();
  vb.origin_in_object = vb.object_from_world * (centre - box.world_from_object.translation());
  vb.half = box.half_size;
  // Horizontal wedge from the camera over the box's 8 corners (world x, y).
  const Eigen::Vector2d c = centre.head<2>();
  const Eigen::Vector2d mid = box.world_from_object.translation().head<2>() - c;
  const double radius = box.half_size.head<2>().norm() + 2 * box.half_size.z();
  if (mid.norm() <= 1.5 * radius + 0.5) return vb;
  const double heading = std::atan2(mid.y(), mid.x());
  double lo = 0, hi = 0;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner((k & 1 ? 1 : -1) * box.half_size.x(),
                                 (k & 2 ? 1 : -1) * box.half_size.y(),
                                 k & 4 ? -2 * box.half_size.z() : 0.0);
    const Eigen::Vector2d p = (box.world_from_object * corner).head<2>() - c;
    double a = std::atan2(p.y(), p.x()) - heading;
    a = std::remainder(a, 2 * M_PI);
    lo = std::min(lo, a);
    hi = std::max(hi, a);
  }
  lo = heading + lo - 1e-6;
  hi = heading + hi + 1e-6;
  vb.cull = true;
  vb.edge_lo = Eigen::Vector2d(std::cos(lo), std::sin(lo));
  vb.edge_hi = Eigen::Vector2d(std::cos(hi), std::sin(hi));
  return vb;
}

FreeShareView PrepareView(const SynthGroundTruth& gt, size_t frame) {
  BIPM_CHECK(frame < gt.world_from_vehicle.size(), "GT free share: view frame ", frame,
             " out of range (", gt.world_from_vehicle.size(), " frames)");
  const SynthScene& scene = *gt.scene;
  FreeShareView view;
  const Pose& world_from_vehicle = gt.world_from_vehicle[frame];
  view.vehicle_from_world = world_from_vehicle.linear().transpose();
  view.centre = world_from_vehicle.translation();
  for (const ObjectBox& box : scene.ObjectsAt(scene.TimeOf(gt.timestamps[frame]))) {
    view.boxes.push_back(MakeViewBox(box, view.centre));
  }
  return view;
}

// Segment (origin, origin + dir), t in [0, 1], against the box (slab test, as
// the renderer intersects its rays with the boxes).
bool SegmentHitsBox(const ViewBox& b, const Eigen::Vector3d& dir) {
  const double lo[3] = {-b.half.x(), -b.half.y(), -2 * b.half.z()};
  const double hi[3] = {b.half.x(), b.half.y(), 0.0};
  double t_near = 0.0, t_far = 1.0;
  for (int a = 0; a < 3; ++a) {
    const double o = b.origin_in_object[a];
    if (std::abs(dir[a]) < 1e-15) {
      if (o < lo[a] || o > hi[a]) return false;
      continue;
    }
    double t1 = (lo[a] - o) / dir[a], t2 = (hi[a] - o) / dir[a];
    if (t1 > t2) std::swap(t1, t2);
    t_near = std::max(t_near, t1);
    t_far = std::min(t_far, t2);
    if (t_near > t_far) return false;
  }
  return t_near < 1.0;
}

// Whether a world direction from the camera centre meets a box first.
bool Occluded(const FreeShareView& view, const Eigen::Vector3d& dir) {
  for (const ViewBox& b : view.boxes) {
    if (b.cull) {
      const double cross_lo = b.edge_lo.x() * dir.y() - b.edge_lo.y() * dir.x();
      const double cross_hi = dir.x() * b.edge_hi.y() - dir.y() * b.edge_hi.x();
      if (cross_lo < 0 || cross_hi < 0) continue;
    }
    if (SegmentHitsBox(b, b.object_from_world * dir)) return true;
  }
  return false;
}

// The synth camera's image test: does a point in the vehicle (= camera) frame
// land on the raw image, clear of the bonnet?
class RawImageTest {
 public:
  explicit RawImageTest(const SynthScene& scene)
      : image_from_camera_(scene.camera().image_from_camera()),
        K_(scene.camera().K()),
        K_raw_(scene.camera().K_raw()),
        lens_(scene.camera().distortion()),
        bonnet_(scene.options().bonnet),
        width_(scene.camera().width()),
        height_(scene.camera().height()) {}

  bool Sees(const Eigen::Vector3d& p) const {
    if (p.x() <= 1e-6) return false;
    if (bonnet_.enabled && p.z() > 1e-12) {
      const double k = bonnet_.drop / p.z(), bx = k * p.x(), by = k * p.y();
      if (k < 1.0 && std::abs(by) <= bonnet_.half_width &&
          bx <= bonnet_.front - bonnet_.curvature * by * by) {
        return false;
      }
    }
    // camera.ProjectToRaw(p), inlined (it dominated the cost).
    const Eigen::Vector3d pi = image_from_camera_ * p;
    if (pi.z() <= 1e-9) return false;
    const Eigen::Vector3d h = K_ * pi;
    const double nx = (h.x() / h.z() - K_(0, 2)) / K_(0, 0);
    const double ny = (h.y() / h.z() - K_(1, 2)) / K_(1, 1);
    if (nx * nx + ny * ny > 4.0) return false;  // past the lens's valid field
    const Eigen::Vector2d d = lens_.Distort(Eigen::Vector2d(nx, ny));
    const double raw_x = K_raw_(0, 0) * d.x() + K_raw_(0, 1) * d.y() + K_raw_(0, 2);
    const double raw_y = K_raw_(1, 1) * d.y() + K_raw_(1, 2);
    return raw_x >= -0.5 && raw_x < width_ - 0.5 && raw_y >= -0.5 && raw_y < height_ - 0.5;
  }

 private:
  Pose image_from_camera_;
  Eigen::Matrix3d K_, K_raw_;
  RadialTangential lens_;
  SynthBonnetOptions bonnet_;
  double width_, height_;
};

}  // namespace

void RenderGroundTruthFreeShare(const SynthGroundTruth& gt, size_t label_frame,
                                const std::vector<size_t>& view_frames, const RoadPlane& plane,
                                const BevGrid& grid, cv::Mat* share, cv::Mat* views) {
  grid.Validate();
  plane.Validate();
  BIPM_CHECK(share != nullptr, "GT free share: no output");
  BIPM_CHECK(label_frame < gt.world_from_vehicle.size(), "GT free share: frame ", label_frame,
             " out of range (", gt.world_from_vehicle.size(), " frames)");
  const SynthWorld& world = gt.scene->world();
  const RawImageTest camera(*gt.scene);
  std::vector<FreeShareView> prepared;
  prepared.reserve(view_frames.size());
  for (const size_t frame : view_frames) prepared.push_back(PrepareView(gt, frame));

  const Pose world_from_road = gt.world_from_vehicle[label_frame] * plane.VehicleFromRoad();
  const int rows = grid.rows(), cols = grid.cols();
  share->create(rows, cols, CV_8UC1);
  if (views) views->create(rows, cols, CV_8UC1);
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 4), [&](const tbb::blocked_range<int>& range) {
    std::vector<Eigen::Vector3d> points(cols);
    std::vector<int> seeing(cols), free(cols);
    for (int r = range.begin(); r < range.end(); ++r) {
      for (int c = 0; c < cols; ++c) {
        const Eigen::Vector2d xy = grid.CellCenter(r, c);
        const Eigen::Vector2d w = SurfacePoint(world, world_from_road, xy.x(), xy.y());
        points[c] = world.road().has_slope()
                        ? Eigen::Vector3d(w.x(), w.y(), world.SurfaceZ(w.x(), w.y()))
                        : world_from_road * Eigen::Vector3d(xy.x(), xy.y(), 0.0);
      }
      std::fill(seeing.begin(), seeing.end(), 0);
      std::fill(free.begin(), free.end(), 0);
      for (const FreeShareView& view : prepared) {
        for (int c = 0; c < cols; ++c) {
          const Eigen::Vector3d dir = points[c] - view.centre;
          if (!camera.Sees(view.vehicle_from_world * dir)) continue;
          ++seeing[c];
          if (!Occluded(view, dir)) ++free[c];
        }
      }
      uint8_t* share_row = share->ptr<uint8_t>(r);
      uint8_t* views_row = views ? views->ptr<uint8_t>(r) : nullptr;
      for (int c = 0; c < cols; ++c) {
        share_row[c] =
            seeing[c] == 0
                ? 0
                : static_cast<uint8_t>((510 * free[c] + seeing[c]) / (2 * seeing[c]));  // round
        if (views_row) views_row[c] = static_cast<uint8_t>(std::min(seeing[c], 255));
      }
    }
  });
}

cv::Mat LoadGroundTruthObjectMask(const SynthGroundTruth& gt, size_t frame_index) {
  BIPM_CHECK(frame_index < gt.timestamps.size(), "object mask: frame out of range");
  const fs::path path =
      gt.traversal_dir / "gt" / "objects" / (std::to_string(gt.timestamps[frame_index]) + ".png");
  cv::Mat mask = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  const auto& c = gt.scene->options().camera;
  if (mask.empty() || mask.type() != CV_8UC1 || mask.cols != c.width || mask.rows != c.height) {
    throw InputError(path.string(), "missing or not a single-channel 8-bit mask of the image size");
  }
  return mask;
}

OrthophotoGeoreference ReadOrthophotoGeoreference(const fs::path& yaml_path) {
  YAML::Node root;
  try {
    root = YAML::Load(ReadText(yaml_path));
  } catch (const YAML::Exception& e) {
    throw InputError(yaml_path.string(), e.mark.line + 1, e.msg);
  }
  OrthophotoGeoreference g;
  try {
    g.resolution = root["resolution"].as<double>();
    g.x_max = root["x_max"].as<double>();
    g.y_min = root["y_min"].as<double>();
    g.width = root["width"].as<int>();
    g.height = root["height"].as<int>();
  } catch (const YAML::Exception& e) {
    throw InputError(yaml_path.string(), "needs resolution, x_max, y_min, width, height");
  }
  if (!(g.resolution > 0) || g.width <= 0 || g.height <= 0) {
    throw InputError(yaml_path.string(), "bad orthophoto size or resolution");
  }
  return g;
}

void RenderOrthophoto(const SynthScene& scene, OrthophotoGeoreference* geo, cv::Mat* bgr,
                      cv::Mat* markings) {
  const auto& o = scene.options();
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (size_t i = 0; i < scene.frame_count(); ++i) {
    const Eigen::Vector3d p = scene.FrameWorldFromVehicle(i).translation();
    xmin = std::min(xmin, p.x());
    xmax = std::max(xmax, p.x());
    ymin = std::min(ymin, p.y());
    ymax = std::max(ymax, p.y());
  }
  const double res = o.gt.orthophoto_resolution, margin = o.gt.orthophoto_margin;
  geo->resolution = res;
  geo->x_max = std::ceil((xmax + margin) / res) * res;
  geo->y_min = std::floor((ymin - margin) / res) * res;
  geo->height = static_cast<int>(std::ceil((geo->x_max - (xmin - margin)) / res));
  geo->width = static_cast<int>(std::ceil((ymax + margin - geo->y_min) / res));
  BIPM_CHECK(static_cast<double>(geo->width) * geo->height <= 64e6, "orthophoto of ", geo->width,
             "x", geo->height, " pixels is too large; raise gt.orthophoto_resolution");
  // The orthophoto is a BEV grid with north up in the world frame.
  SynthGroundTruth gt;
  gt.scene = std::shared_ptr<const SynthScene>(&scene, [](const SynthScene*) {});
  gt.world_from_vehicle = {Pose::Identity()};
  gt.timestamps = {0};
  BevGrid grid;
  grid.resolution = res;
  grid.x_max = geo->x_max;
  grid.x_min = geo->x_max - geo->height * res;
  grid.y_min = geo->y_min;
  grid.y_max = geo->y_min + geo->width * res;
  // Identity world_from_road: a level plane through the world origin.
  RoadPlane level{1.0, 0.0, 0.0};
  Pose world_from_vehicle = level.RoadFromVehicle();
  gt.world_from_vehicle = {world_from_vehicle};
  RenderBevLayers(gt, 0, level, grid, o.gt.orthophoto_supersample, bgr, markings);
}

}  // namespace bipm
