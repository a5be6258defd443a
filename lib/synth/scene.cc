#include "synth/scene.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "synth/story.h"
#include "synth/synth_random.h"
#include "synth/traffic.h"

namespace bipm {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Daytime sky by elevation of a world ray (z down, so elevation = -dir.z).
Eigen::Vector3f SkyColour(float dir_z, bool night) {
  if (night) return Eigen::Vector3f(0.020f, 0.015f, 0.012f);
  const float e = std::clamp(-dir_z, 0.0f, 1.0f);
  const float w = std::sqrt(e);
  const Eigen::Vector3f horizon(0.86f, 0.82f, 0.78f), zenith(0.82f, 0.56f, 0.36f);
  return horizon * (1 - w) + zenith * w;
}

struct SlabHit {
  float t = kInf;
  Eigen::Vector3f normal_local{0, 0, 0};
  Eigen::Vector3f point_local{0, 0, 0};
};

// Ray (o, d) in the box frame against [-hx, hx] x [-hy, hy] x [-2hz, 0].
bool IntersectBox(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& h,
                  SlabHit* hit) {
  const float lo[3] = {-h.x(), -h.y(), -2 * h.z()};
  const float hi[3] = {h.x(), h.y(), 0.0f};
  float t_near = -kInf, t_far = kInf;
  int axis = -1;
  float sign = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12f) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    float t1 = (lo[a] - o[a]) / d[a], t2 = (hi[a] - o[a]) / d[a];
    float s = -1;
    if (t1 > t2) {
      std::swap(t1, t2);
      s = 1;
    }
    if (t1 > t_near) {
      t_near = t1;
      axis = a;
      sign = s;
    }
    t_far = std::min(t_far, t2);
    if (t_near > t_far) return false;
  }
  if (t_near <= 0 || axis < 0) return false;
  hit->t = t_near;
  hit->normal_local = Eigen::Vector3f::Zero();
  hit->normal_local[axis] = sign;
  hit->point_local = o + t_near * d;
  return true;
}

// Headlight irradiance at a point in the vehicle frame with surface normal n (vehicle frame).
float Headlights(const Eigen::Vector3f& p, const Eigen::Vector3f& n, float intensity) {
  float total = 0;
  for (float side : {-0.7f, 0.7f}) {
    const Eigen::Vector3f v = p - Eigen::Vector3f(1.5f, side, 0.9f);
    const float r2 = std::max(v.squaredNorm(), 0.25f);
    const float r = std::sqrt(r2);
    const float horizontal = std::atan2(v.y(), v.x());
    const float vertical = std::atan2(v.z(), std::hypot(v.x(), v.y())) - 0.03f;
    if (v.x() <= 0) continue;
    const float beam =
        std::exp(-(horizontal * horizontal) / 0.09f - (vertical * vertical) / 0.0064f);
    const float cosine = std::max(0.0f, -n.dot(v) / r);
    total += intensity * beam * cosine / r2;
  }
  return total;
}

// The ego bonnet: glossy dark paint reflecting the sky by day (dir_z: the
// world ray's z, ray_x: the camera ray's x), lit by the ambient at night.
Eigen::Vector3f BonnetColour(float dir_z, float ray_x, bool night, float ambient) {
  const Eigen::Vector3f paint(0.10f, 0.06f, 0.05f);
  if (night) return paint * ambient;
  return paint + 0.30f * SkyColour(-std::abs(dir_z), false) * (0.5f + 0.5f * ray_x);
}

}  // namespace

SynthScene::SynthScene(const SynthOptions& options) : options_(options) {
  options_.Validate();
  const auto& dr = options_.drive;
  const double T = options_.DurationSeconds();
  t_brake_ = dr.brake_start_fraction * T;
  t_stop_ = t_brake_ + dr.brake_fraction * T;
  t_go_ = t_stop_ + dr.stop_fraction * T;
  t_cruise_ = t_go_ + dr.accelerate_fraction * T;
  s_brake_ = dr.speed_start * t_brake_;
  s_stop_ = s_brake_ + dr.speed_start * (t_stop_ - t_brake_) / 2;
  s_cruise_ = s_stop_ + dr.speed_end * (t_cruise_ - t_go_) / 2;
  t_lane_ = dr.lane_change_start_fraction * T;
  lane_seconds_ = options_.LaneChangeSeconds();

  for (int i = 0; i < dr.frames; ++i) {
    timestamps_.push_back(dr.start_timestamp + static_cast<int64_t>(std::llround(
                                                   i * 1e6 / options_.camera.frame_rate_hz)));
  }
  RoadLayout layout;
  layout.drive_length = DriveS(T);
  layout.stop_s = s_stop_;
  world_ = std::make_unique<SynthWorld>(options_, layout);
  d_from_ = world_->kerbside_lane_d();
  d_to_ = world_->inner_lane_d();

  const auto k = options_.Intrinsics();
  Eigen::Matrix3d K;
  K << k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1;
  RadialTangential lens;
  lens.k1 = options_.camera.k1;
  lens.k2 = options_.camera.k2;
  lens.p1 = options_.camera.p1;
  lens.p2 = options_.camera.p2;
  lens.k3 = options_.camera.k3;
  camera_ = std::make_unique<OpencvCameraModel>(options_.camera.width, options_.camera.height, K, K,
                                                lens, RobotcarCameraFromImage().inverse());
  BuildObjects();
  BuildLighting();
}

RoadPlane SynthScene::road_plane() const {
  return RoadPlane{options_.mount.height, options_.mount.pitch, options_.mount.roll};
}

double SynthScene::TimeOf(int64_t timestamp) const {
  return static_cast<double>(timestamp - options_.drive.start_timestamp) * 1e-6;
}

double SynthScene::DriveS(double t) const {
  const auto& dr = options_.drive;
  if (t < t_brake_) return dr.speed_start * t;
  if (t < t_stop_) {
    const double len = t_stop_ - t_brake_, u = (t - t_brake_) / len;
    return s_brake_ + dr.speed_start * len * 0.5 * (u + std::sin(M_PI * u) / M_PI);
  }
  if (t < t_go_) return s_stop_;
  if (t < t_cruise_) {
    const double len = t_cruise_ - t_go_, u = (t - t_go_) / len;
    return s_stop_ + dr.speed_end * len * 0.5 * (u - std::sin(M_PI * u) / M_PI);
  }
  return s_cruise_ + dr.speed_end * (t - t_cruise_);
}

double SynthScene::DriveD(double t) const {
  if (lane_seconds_ <= 0 || t <= t_lane_) return d_from_;
  if (t >= t_lane_ + lane_seconds_) return d_to_;
  const double u = (t - t_lane_) / lane_seconds_;
  return d_from_ + (d_to_ - d_from_) * 0.5 * (1 - std::cos(M_PI * u));
}

Pose SynthScene::WorldFromVehicle(double t) const {
  const double s = DriveS(t), d = DriveD(t);
  // Heading offset from the velocity in road coordinates (central differences).
  const double h = 1e-3;
  const double ds = (DriveS(t + h) - DriveS(t - h)) / (2 * h);
  const double dd = (DriveD(t + h) - DriveD(t - h)) / (2 * h);
  const RoadCentreline& road = world_->road();
  const double curvature = (road.Heading(s + 0.01) - road.Heading(s - 0.01)) / 0.02;
  const double along = (1 - curvature * d) * ds;
  const double psi = (std::abs(along) + std::abs(dd) > 1e-9) ? std::atan2(dd, along) : 0.0;
  Pose world_from_road = road.WorldFromRoadAt(s, d);
  world_from_road.linear() = world_from_road.linear() * RotationZ(psi);
  return world_from_road * road_plane().RoadFromVehicle();
}

void SynthScene::BuildObjects() {
  if (options_.objects.traffic == "random") {
    BuildRandomTraffic();
    return;
  }
  StoryRoad road;
  road.duration = options_.DurationSeconds();
  road.v_max = std::max(options_.drive.speed_start, options_.drive.speed_end);
  road.lane_width = options_.road.lane_width;
  road.s_stop = s_stop_;
  road.t_stop = t_stop_;
  road.d_from = d_from_;
  road.oncoming_d = world_->oncoming_lane_d();
  road.inner_d = world_->inner_lane_d();
  road.kerbside_d = world_->kerbside_lane_d();
  road.cycle_d = world_->cycle_lane_d();
  road.drive_s = [this](double t) { return DriveS(t); };
  objects_ = StoryObjects(road, options_.seed, options_.objects.count);
}

void SynthScene::BuildRandomTraffic() {
  TrafficRoad road;
  road.duration = options_.DurationSeconds();
  road.v_max = std::max(options_.drive.speed_start, options_.drive.speed_end);
  road.drive_length = world_->layout().drive_length;
  road.lane_width = options_.road.lane_width;
  road.oncoming_d = world_->oncoming_lane_d();
  road.inner_d = world_->inner_lane_d();
  road.kerbside_d = world_->kerbside_lane_d();
  road.cycle_d = world_->cycle_lane_d();
  road.drive_s = [this](double t) { return DriveS(t); };
  road.drive_d = [this](double t) { return DriveD(t); };
  objects_ = RandomTraffic(road, options_.seed, options_.objects.count);
}

std::vector<ObjectBox> SynthScene::ObjectsAt(double t) const {
  std::vector<ObjectBox> boxes;
  for (const SynthObject& o : objects_) {
    const double s = o.s0 + o.vs * t, d = o.d0 + o.vd * t;
    ObjectBox box;
    box.world_from_object = world_->road().WorldFromRoadAt(s, d);
    box.world_from_object.linear() =
        box.world_from_object.linear() * RotationZ(std::atan2(o.vd, o.vs));
    box.half_size = Eigen::Vector3d(o.length / 2, o.width / 2, o.height / 2);
    box.object = &o;
    boxes.push_back(box);
  }
  return boxes;
}

void SynthScene::BuildLighting() {
  const auto& l = options_.lighting;
  const size_t n = timestamps_.size();
  brightness_.assign(n, 1.0);
  const double T = options_.DurationSeconds();
  double z = HashGaussian(options_.seed, 77, 0);
  for (size_t f = 0; f < n; ++f) {
    if (f > 0) z = 0.8 * z + 0.6 * HashGaussian(options_.seed, 77, f);
    const double t = TimeOf(timestamps_[f]);
    double scene = 1.0, exposure = 1.0;
    if (l.sudden_change_gain != 1.0 && t >= l.sudden_change_fraction * T) {
      scene = l.sudden_change_gain;
      // Frames since the change; the auto-exposure then compensates gradually.
      const double k = (t - l.sudden_change_fraction * T) * options_.camera.frame_rate_hz;
      const double adapt = l.adaptation_frames > 0 ? 1.0 - std::exp(-k / l.adaptation_frames) : 1.0;
      exposure = 1.0 + (1.0 / scene - 1.0) * adapt;
    }
    brightness_[f] = scene * exposure * std::exp(l.exposure_jitter * z);
  }
}

const SynthScene::RayTable& SynthScene::Rays() const {
  std::call_once(rays_once_, [this] {
    auto table = std::make_unique<RayTable>();
    const int w = camera_->width(), h = camera_->height(), S = options_.camera.supersample;
    const size_t per_pixel = static_cast<size_t>(S) * S;
    table->rays.resize(static_cast<size_t>(w) * h * per_pixel);
    table->bonnet.assign(table->rays.size(), 0);
    const auto& b = options_.bonnet;
    tbb::parallel_for(tbb::blocked_range<int>(0, h, 4), [&](const tbb::blocked_range<int>& range) {
      for (int v = range.begin(); v < range.end(); ++v) {
        for (int u = 0; u < w; ++u) {
          for (int j = 0; j < S; ++j) {
            for (int i = 0; i < S; ++i) {
              const Eigen::Vector2d raw(u + (i + 0.5) / S - 0.5, v + (j + 0.5) / S - 0.5);
              const auto undistorted = camera_->RawToUndistorted(raw);
              BIPM_CHECK(undistorted, "synth: the lens model has no ray for raw pixel (", raw.x(),
                         ", ", raw.y(), ")");
              const Eigen::Vector3d ray = camera_->RayFromUndistorted(*undistorted);
              const size_t index = (static_cast<size_t>(v) * w + u) * per_pixel + j * S + i;
              table->rays[index] = ray.cast<float>();
              if (b.enabled && ray.z() > 1e-6) {
                const double t = b.drop / ray.z();
                const double x = t * ray.x(), y = t * ray.y();
                table->bonnet[index] =
                    std::abs(y) <= b.half_width && x <= b.front - b.curvature * y * y;
              }
            }
          }
        }
      }
    });
    if (!world_->road().has_slope()) BuildLevelTable(table.get());
    rays_ = std::move(table);
  });
  return *rays_;
}

void SynthScene::BuildLevelTable(RayTable* table) const {
  const int w = camera_->width(), h = camera_->height(), S = options_.camera.supersample;
  const int per_pixel = S * S;
  const Eigen::Matrix3d road_from_camera = road_plane().RoadFromVehicle().linear();
  const double height = options_.mount.height;
  const bool night = options_.lighting.night;
  const float ambient = night ? static_cast<float>(options_.lighting.night_ambient) : 1.0f;
  const float headlight = static_cast<float>(options_.lighting.headlight_intensity);
  const float fog = static_cast<float>(options_.lighting.fog_distance);
  const float pixel_angle = static_cast<float>(1.0 / (camera_->K()(0, 0) * S));
  const Eigen::Vector3f haze = SkyColour(0.0f, false);
  const Eigen::Vector3f up_in_camera =
      (road_from_camera.transpose() * Eigen::Vector3d(0, 0, -1)).cast<float>();
  table->level.assign(static_cast<size_t>(w) * h, {});
  std::vector<uint32_t> counts(static_cast<size_t>(w) * h, 0);
  std::vector<RayTable::LevelRay> rays(static_cast<size_t>(w) * h * per_pixel);
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 4), [&](const tbb::blocked_range<int>& range) {
    for (int v = range.begin(); v < range.end(); ++v) {
      for (int u = 0; u < w; ++u) {
        const size_t pixel = static_cast<size_t>(v) * w + u;
        RayTable::LevelPixel& lp = table->level[pixel];
        Eigen::Vector2d hits[64];
        float weights[64];
        int n = 0;
        Eigen::Vector2d mean = Eigen::Vector2d::Zero();
        float footprint = 0;
        for (int k = 0; k < per_pixel; ++k) {
          const Eigen::Vector3f& ray = table->rays[pixel * per_pixel + k];
          const Eigen::Vector3d d = road_from_camera * ray.cast<double>();
          const float dz = static_cast<float>(d.z());
          if (table->bonnet[pixel * per_pixel + k]) {
            lp.fixed_bgr += BonnetColour(dz, ray.x(), night, ambient);
            continue;
          }
          const double t = d.z() > 1e-7 ? height / d.z() : 1e30;
          if (t >= 3000.0) {
            lp.fixed_bgr += SkyColour(dz, night);
            continue;
          }
          const float tf = static_cast<float>(t);
          const float fog_weight = (!night && fog > 0) ? 1.0f - std::exp(-tf / fog) : 0.0f;
          const float light =
              night ? ambient + Headlights(tf * ray, up_in_camera, headlight) : 1.0f;
          lp.fixed_bgr += haze * fog_weight;
          hits[n] = t * d.head<2>();
          weights[n] = light * (1 - fog_weight);
          mean += hits[n];
          footprint += tf * pixel_angle / std::sqrt(std::max(std::abs(dz), 0.02f));
          ++n;
        }
        lp.ground_count = static_cast<uint8_t>(n);
        counts[pixel] = static_cast<uint32_t>(n);
        if (n == 0) continue;
        mean /= n;
        lp.mean_offset = mean.cast<float>();
        lp.footprint = footprint / n * static_cast<float>(S);
        for (int k = 0; k < n; ++k) {
          rays[pixel * per_pixel + k] = {(hits[k] - mean).cast<float>(), weights[k]};
        }
      }
    }
  });
  // Compact the ground rays in pixel order.
  size_t total = 0;
  for (size_t pixel = 0; pixel < counts.size(); ++pixel) {
    table->level[pixel].first = static_cast<uint32_t>(total);
    total += counts[pixel];
  }
  table->level_rays.resize(total);
  for (size_t pixel = 0; pixel < counts.size(); ++pixel) {
    for (uint32_t k = 0; k < counts[pixel]; ++k) {
      table->level_rays[table->level[pixel].first + k] = rays[pixel * per_pixel + k];
    }
  }
}

cv::Mat SynthScene::BonnetMask() const {
  const RayTable& table = Rays();
  const int w = camera_->width(), h = camera_->height(), S = options_.camera.supersample;
  cv::Mat mask(h, w, CV_8UC1, cv::Scalar(0));
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const size_t base = (static_cast<size_t>(v) * w + u) * S * S;
      for (int k = 0; k < S * S; ++k) {
        if (table.bonnet[base + k]) mask.at<uint8_t>(v, u) = 255;
      }
    }
  }
  return mask;
}

// RenderFrame's work for one frame: the frame's pose, light and sensor
// constants and its objects, computed once, then per row, pixel and ray.
// Level pixels (flat road, no object near) take the ray table's precomputed
// road hits; the others trace every ray.
class SynthScene::FrameRenderer {
 public:
  FrameRenderer(const SynthScene& scene, size_t frame);

  void Render(RenderedFrame* out, bool with_bgr, bool with_clean_bgr) const {
    out->mosaic.create(h_, w_, CV_8UC1);
    out->object_mask.create(h_, w_, CV_8UC1);
    if (with_bgr) out->bgr.create(h_, w_, CV_8UC3);
    if (with_clean_bgr) out->clean_bgr.create(h_, w_, CV_8UC3);
    tbb::parallel_for(tbb::blocked_range<int>(0, h_, 2), [&](const tbb::blocked_range<int>& range) {
      RenderRows(range, out, with_bgr, with_clean_bgr);
    });
  }

 private:
  // A moving object in this frame: its box seen from the camera centre, and
  // the raw-image rectangle that can contain it (other pixels skip it).
  struct FrameObject {
    Eigen::Matrix3f object_from_world;
    Eigen::Vector3f origin_in_object;  // camera centre in the object frame
    Eigen::Vector3f half;
    int u0, u1, v0, v1;
    const SynthObject* object;
  };
  // A ray's road hit, shaded once the pixel's texture is known.
  struct GroundHit {
    Eigen::Vector2f xy;
    float light, fog;
  };
  // Row v of the outputs; bgr and clean are null when not requested.
  struct RowOut {
    uint8_t* mosaic;
    uint8_t* mask;
    uint8_t* bgr;
    uint8_t* clean;
  };
  // A pixel's road hits, shaded together once its rays are traced.
  struct GroundSamples {
    GroundHit* hits;
    int count = 0;
    Eigen::Vector2f xy_sum = Eigen::Vector2f::Zero();
    float footprint_sum = 0;
  };

  // The box as seen from the camera at origin; false when it is entirely
  // behind the camera or outside the image.
  static bool ProjectObject(const ObjectBox& box, const Eigen::Vector3d& origin,
                            const Pose& vehicle_from_world, const OpencvCameraModel& camera,
                            FrameObject* fo) {
    const int w = camera.width(), h = camera.height();
    fo->object_from_world = box.world_from_object.linear().transpose().cast<float>();
    fo->origin_in_object = (box.world_from_object.inverse() * origin).cast<float>();
    fo->half = box.half_size.cast<float>();
    fo->object = box.object;
    const Pose vehicle_from_object = vehicle_from_world * box.world_from_object;
    double umin = 1e30, umax = -1e30, vmin = 1e30, vmax = -1e30;
    bool whole = false;
    int in_front = 0;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d corner((c & 1 ? 1 : -1) * box.half_size.x(),
                                   (c & 2 ? 1 : -1) * box.half_size.y(),
                                   c & 4 ? -2 * box.half_size.z() : 0.0);
      const Eigen::Vector3d p = vehicle_from_object * corner;
      if (p.x() > 0) ++in_front;
      // Near or behind the camera plane the projected corners bound nothing.
      const auto raw = p.x() > 0.2 ? camera.ProjectToRaw(p) : std::nullopt;
      if (!raw) {
        whole = true;
        continue;
      }
      umin = std::min(umin, raw->x());
      umax = std::max(umax, raw->x());
      vmin = std::min(vmin, raw->y());
      vmax = std::max(vmax, raw->y());
    }
    if (in_front == 0) return false;  // entirely behind the camera
    if (whole) {
      fo->u0 = 0;
      fo->u1 = w - 1;
      fo->v0 = 0;
      fo->v1 = h - 1;
      return true;
    }
    // Edges bow under distortion: pad the corner rectangle.
    const double pad = 4 + 0.04 * std::max(w, h);
    fo->u0 = static_cast<int>(std::max(0.0, std::floor(umin - pad)));
    fo->u1 = static_cast<int>(std::min(w - 1.0, std::ceil(umax + pad)));
    fo->v0 = static_cast<int>(std::max(0.0, std::floor(vmin - pad)));
    fo->v1 = static_cast<int>(std::min(h - 1.0, std::ceil(vmax + pad)));
    return fo->u0 <= fo->u1 && fo->v0 <= fo->v1;
  }

  void RenderRows(const tbb::blocked_range<int>& range, RenderedFrame* out, bool with_bgr,
                  bool with_clean_bgr) const {
    std::vector<const FrameObject*> row_objects;
    std::vector<GroundHit> ground(per_pixel_);
    for (int v = range.begin(); v < range.end(); ++v) {
      row_objects.clear();
      for (const auto& fo : objects_) {
        if (v >= fo.v0 && v <= fo.v1) row_objects.push_back(&fo);
      }
      const RowOut row{out->mosaic.ptr<uint8_t>(v), out->object_mask.ptr<uint8_t>(v),
                       with_bgr ? out->bgr.ptr<uint8_t>(v) : nullptr,
                       with_clean_bgr ? out->clean_bgr.ptr<uint8_t>(v) : nullptr};
      for (int u = 0; u < w_; ++u) {
        bool object_hit = false;
        const Eigen::Vector3f sum = ShadePixel(v, u, row_objects, ground.data(), &object_hit);
        row.mask[u] = object_hit ? 255 : 0;
        WritePixel(v, u, sum, row);
      }
    }
  }

  // The sum over the pixel's rays of the light they bring (before exposure).
  Eigen::Vector3f ShadePixel(int v, int u, const std::vector<const FrameObject*>& row_objects,
                             GroundHit* ground, bool* object_hit) const {
    bool generic = !level_;
    for (const FrameObject* fo : row_objects) generic |= u >= fo->u0 && u <= fo->u1;
    if (!generic) return LevelPixel(v, u);
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    GroundSamples samples{ground};
    const size_t base = (static_cast<size_t>(v) * w_ + u) * per_pixel_;
    for (int k = 0; k < per_pixel_; ++k) {
      TraceRay(base + k, u, row_objects, &sum, object_hit, &samples);
    }
    if (samples.count > 0) ShadeGround(samples, &sum);
    return sum;
  }

  // A level pixel: the table's fixed light plus the road under its rays,
  // the table's road-frame hits rotated and shifted to this frame's pose.
  Eigen::Vector3f LevelPixel(int v, int u) const {
    const RayTable::LevelPixel& lp = table_.level[static_cast<size_t>(v) * w_ + u];
    Eigen::Vector3f sum = lp.fixed_bgr;
    if (lp.ground_count == 0) return sum;
    const Eigen::Vector2d xy = origin_xy_ + level_xy_ * lp.mean_offset.cast<double>();
    Eigen::Matrix2d jacobian;
    const Eigen::Vector2d sd_centre = road_.ToCurvilinear(xy.x(), xy.y(), &jacobian);
    const Eigen::Matrix2f M = (jacobian * level_xy_).cast<float>();
    const Eigen::Vector2f texture = world_.Texture(xy.x(), xy.y(), lp.footprint);
    Eigen::Vector2d sd[64];
    Eigen::Vector2d lo(1e30, 1e30), hi(-1e30, -1e30);
    float weight = 0;
    for (int k = 0; k < lp.ground_count; ++k) {
      const RayTable::LevelRay& lr = table_.level_rays[lp.first + k];
      sd[k] = sd_centre + (M * lr.offset).cast<double>();
      lo = lo.cwiseMin(sd[k]);
      hi = hi.cwiseMax(sd[k]);
      weight += lr.weight;
    }
    // One material lookup when the footprint lies inside one material.
    SurfaceMaterial material;
    if (world_.UniformMaterial(lo.x(), hi.x(), lo.y(), hi.y(), &material)) {
      sum += SynthWorld::Compose(material, texture).albedo_bgr * weight;
    } else {
      for (int k = 0; k < lp.ground_count; ++k) {
        material = world_.Material(sd[k].x(), sd[k].y());
        sum += SynthWorld::Compose(material, texture).albedo_bgr *
               table_.level_rays[lp.first + k].weight;
      }
    }
    return sum;
  }

  // One ray of a traced pixel: the bonnet, the nearest object, the road
  // (kept in samples for ShadeGround) or the sky, through the haze.
  void TraceRay(size_t index, int u, const std::vector<const FrameObject*>& row_objects,
                Eigen::Vector3f* sum, bool* object_hit, GroundSamples* samples) const {
    const Eigen::Vector3f& ray = table_.rays[index];
    const Eigen::Vector3f d = R_ * ray;
    if (table_.bonnet[index]) {
      *sum += BonnetColour(d.z(), ray.x(), night_, ambient_);
      return;
    }
    float t_hit = GroundT(d);
    const FrameObject* hit_object = nullptr;
    SlabHit hit;
    for (const FrameObject* fo : row_objects) {
      if (u < fo->u0 || u > fo->u1) continue;
      SlabHit candidate;
      const Eigen::Vector3f dl = fo->object_from_world * d;
      if (IntersectBox(fo->origin_in_object, dl, fo->half, &candidate) && candidate.t < t_hit) {
        t_hit = candidate.t;
        hit = candidate;
        hit_object = fo;
      }
    }
    float fog_weight = 0;
    if (!night_ && fog_ > 0 && t_hit < 3000.0f) fog_weight = 1.0f - std::exp(-t_hit / fog_);
    Eigen::Vector3f colour;
    if (hit_object) {
      *object_hit = true;
      colour = ShadeObject(*hit_object, hit, t_hit, d);
    } else if (t_hit < 3000.0f) {
      AddGroundHit(t_hit, d, fog_weight, samples);
      return;
    } else {
      colour = SkyColour(d.z(), night_);
      fog_weight = 0;
    }
    *sum += colour * (1 - fog_weight) + haze_ * fog_weight;
  }

  // Object surface: its colour (dark windows and lower body on vehicles),
  // lit by the headlights at night, by the sun (with ambient) by day.
  Eigen::Vector3f ShadeObject(const FrameObject& fo, const SlabHit& hit, float t_hit,
                              const Eigen::Vector3f& d) const {
    const SynthObject& o = *fo.object;
    Eigen::Vector3f albedo = o.colour_bgr;
    const float zl = hit.point_local.z(), height = 2 * fo.half.z();
    const bool vehicle = o.kind == SynthObject::Kind::kCar || o.kind == SynthObject::Kind::kVan ||
                         o.kind == SynthObject::Kind::kBus;
    if (vehicle && hit.normal_local.z() == 0 && zl < -0.6f * height && zl > -0.92f * height) {
      albedo = Eigen::Vector3f(0.07f, 0.06f, 0.06f);  // windows
    }
    if (vehicle && hit.normal_local.z() == 0 && zl > -0.3f * height) albedo *= 0.45f;
    const Eigen::Vector3f normal_world = fo.object_from_world.transpose() * hit.normal_local;
    float light;
    if (night_) {
      const Eigen::Vector3f p_vehicle = Rvw_ * (t_hit * d);
      light = ambient_ + Headlights(p_vehicle, Rvw_ * normal_world, headlight_);
    } else {
      light = 0.45f + 0.55f * std::max(0.0f, normal_world.dot(light_dir_world_));
    }
    return albedo * light;
  }

  // A road hit: where, its light (headlights at night) and haze, and its
  // share of the pixel's texture footprint.
  void AddGroundHit(float t_hit, const Eigen::Vector3f& d, float fog_weight,
                    GroundSamples* samples) const {
    const Eigen::Vector3f p = origin_ + t_hit * d;
    GroundHit& g = samples->hits[samples->count++];
    g.xy = p.head<2>();
    g.light = 1.0f;
    if (night_) {
      const Eigen::Vector3f p_vehicle = Rvw_ * (t_hit * d);
      g.light = ambient_ + Headlights(p_vehicle, Rvw_ * Eigen::Vector3f(0, 0, -1), headlight_);
    }
    g.fog = fog_weight;
    samples->xy_sum += g.xy;
    samples->footprint_sum += t_hit * pixel_angle_ / std::sqrt(std::max(std::abs(d.z()), 0.02f));
  }

  // One exact road projection and texture lookup per pixel (filtered over
  // its footprint); the sub-samples' (s, d) follow from the projection's
  // Jacobian, and their geometry (marking edges) is evaluated exactly there.
  void ShadeGround(const GroundSamples& samples, Eigen::Vector3f* sum) const {
    const Eigen::Vector2f xy = samples.xy_sum / static_cast<float>(samples.count);
    Eigen::Matrix2d jacobian;
    const Eigen::Vector2d sd_centre = road_.ToCurvilinear(xy.x(), xy.y(), &jacobian);
    const Eigen::Matrix2f J = jacobian.cast<float>();
    const Eigen::Vector2f texture = world_.Texture(
        xy.x(), xy.y(), samples.footprint_sum / samples.count * static_cast<float>(S_));
    for (int k = 0; k < samples.count; ++k) {
      const GroundHit& g = samples.hits[k];
      const Eigen::Vector2f offset = J * (g.xy - xy);
      const SurfaceMaterial material =
          world_.Material(sd_centre.x() + offset.x(), sd_centre.y() + offset.y());
      const Eigen::Vector3f colour = SynthWorld::Compose(material, texture).albedo_bgr * g.light;
      *sum += colour * (1 - g.fog) + haze_ * g.fog;
    }
  }

  // Distance along the world ray d from the camera to the road (kInf: none).
  float GroundT(const Eigen::Vector3f& d) const {
    if (!slope_) return d.z() > 1e-7f ? -origin_.z() / d.z() : kInf;
    return SlopedGroundT(d);
  }

  // Non-planar road: march through the elevation slab, then bisect.
  float SlopedGroundT(const Eigen::Vector3f& d) const {
    float t_in = 0, t_out = 3000.0f;
    if (d.z() > 1e-7f) {
      t_in = std::max(0.0f, (z_min_ - origin_.z()) / d.z());
      t_out = std::min(t_out, (z_max_ - origin_.z()) / d.z() + 1e-3f);
    } else if (d.z() < -1e-7f) {
      if (origin_.z() < z_min_) return kInf;
      t_out = std::min(t_out, (z_min_ - origin_.z()) / d.z());
    }
    if (Below(t_in, d)) return t_in;
    // Safe steps first: the gap above the surface closes at most at `rate`
    // per unit of t (the ray's descent plus the steepest grade, with margin
    // for the lateral stretch on curves), so no step passes the first hit.
    const float rate = d.z() + max_grade_ * std::hypot(d.x(), d.y());
    if (rate <= 0) return kInf;
    for (int it = 0; it < 32 && t_in < t_out; ++it) {
      const Eigen::Vector3f p = origin_ + t_in * d;
      const float step = (static_cast<float>(world_.SurfaceZ(p.x(), p.y())) - p.z()) / rate;
      if (step < 0.05f) break;
      t_in += step;
    }
    if (t_in >= t_out) return kInf;
    return MarchToGround(d, t_in, t_out);
  }

  // Steps of a quarter metre (2% of the range beyond) to the first point
  // below the surface, then bisection to the hit.
  float MarchToGround(const Eigen::Vector3f& d, float t_in, float t_out) const {
    for (float t = t_in; t < t_out;) {
      const float next = std::min(t_out, t + std::max(0.25f, 0.02f * t));
      if (Below(next, d)) {
        float a = t, b = next;
        for (int it = 0; it < 24; ++it) {
          const float m = 0.5f * (a + b);
          (Below(m, d) ? b : a) = m;
        }
        return b;
      }
      if (next >= t_out) break;
      t = next;
    }
    return kInf;
  }

  // Whether the point at t along d is at or below the road surface (z down).
  bool Below(float t, const Eigen::Vector3f& d) const {
    const Eigen::Vector3f p = origin_ + t * d;
    return p.z() >= static_cast<float>(world_.SurfaceZ(p.x(), p.y()));
  }

  // The sensor: exposure and vignetting, then (unless the clean image is
  // asked for) read and shot noise, quantisation and the Bayer mosaic.
  void WritePixel(int v, int u, const Eigen::Vector3f& sum, const RowOut& row) const {
    const float du = u - cx_, dv = v - cy_;
    const float gain = 255.0f * brightness_ *
                       (1.0f - vignetting_ * (du * du + dv * dv) / r2_corner_) /
                       static_cast<float>(per_pixel_);
    // Bayer GBRG: even rows G B G B ..., odd rows R G R G ... (BGR channel indices).
    const int mosaic_channel = (v % 2 == 0) ? (u % 2 == 0 ? 1 : 0) : (u % 2 == 0 ? 2 : 1);
    const size_t pixel = static_cast<size_t>(v) * w_ + u;
    for (int c = 0; c < 3; ++c) {
      if (!row.bgr && !row.clean && c != mosaic_channel) continue;
      float value = sum[c] * gain;
      if (row.clean) {
        row.clean[3 * u + c] =
            static_cast<uint8_t>(static_cast<int>(std::clamp(value + 0.5f, 0.0f, 255.0f)));
      }
      if (read2_ > 0 || shot2_ > 0) {
        const float sigma = std::sqrt(read2_ + shot2_ * std::max(value, 0.0f));
        value += sigma * HashNoise(noise_key_, 3 * pixel + c);
      }
      const int level = static_cast<int>(std::clamp(value + 0.5f, 0.0f, 255.0f));
      if (c == mosaic_channel) row.mosaic[u] = static_cast<uint8_t>(level);
      if (row.bgr) row.bgr[3 * u + c] = static_cast<uint8_t>(level);
    }
  }

  const SynthWorld& world_;
  const RoadCentreline& road_;
  const RayTable& table_;
  int w_, h_, S_, per_pixel_;
  // Pose: the camera centre and rotations of the world rays.
  Eigen::Vector3f origin_;
  Eigen::Matrix3f R_;    // world_from_vehicle rotation
  Eigen::Matrix3f Rvw_;  // vehicle_from_world rotation
  // Flat road in the level table's pose (level_): its rotation and shift.
  bool level_ = false;
  Eigen::Matrix2d level_xy_;
  Eigen::Vector2d origin_xy_;
  // Road relief.
  bool slope_ = false;
  float z_min_ = 0, z_max_ = 0, max_grade_ = 0;
  // Light.
  bool night_ = false;
  float ambient_ = 1, headlight_ = 0, fog_ = 0;
  Eigen::Vector3f light_dir_world_, haze_;
  float pixel_angle_ = 0;  // texture footprint of a sub-sample per metre of range
  // Sensor.
  float brightness_ = 1, read2_ = 0, shot2_ = 0, vignetting_ = 0, cx_ = 0, cy_ = 0, r2_corner_ = 1;
  uint64_t noise_key_ = 0;
  std::vector<FrameObject> objects_;
};

SynthScene::FrameRenderer::FrameRenderer(const SynthScene& scene, size_t frame)
    : world_(*scene.world_), road_(scene.world_->road()), table_(scene.Rays()) {
  const SynthOptions& options = scene.options_;
  const OpencvCameraModel& camera = *scene.camera_;
  w_ = camera.width();
  h_ = camera.height();
  S_ = options.camera.supersample;
  per_pixel_ = S_ * S_;
  const double t_frame = scene.TimeOf(scene.timestamps_[frame]);
  const Pose world_from_vehicle = scene.WorldFromVehicle(t_frame);
  R_ = world_from_vehicle.linear().cast<float>();
  const Eigen::Vector3d origin_d = world_from_vehicle.translation();
  origin_ = origin_d.cast<float>();
  const Pose vehicle_from_world = world_from_vehicle.inverse();
  Rvw_ = vehicle_from_world.linear().cast<float>();
  // Flat road: world_from_vehicle is a rotation about the vertical and a shift
  // of the level table's road frame, so the table's precomputed hits apply.
  const Eigen::Matrix3d level_rotation =
      world_from_vehicle.linear() * scene.road_plane().RoadFromVehicle().linear().transpose();
  level_ = !table_.level.empty() && std::abs(level_rotation(2, 2) - 1.0) < 1e-9 &&
           std::abs(origin_d.z() + options.mount.height) < 1e-9;
  level_xy_ = level_rotation.topLeftCorner<2, 2>();
  origin_xy_ = origin_d.head<2>();
  slope_ = road_.has_slope();
  z_min_ = static_cast<float>(road_.min_elevation());
  z_max_ = static_cast<float>(road_.max_elevation());
  max_grade_ = static_cast<float>(1.5 * std::abs(options.road.slope_grade));
  night_ = options.lighting.night;
  ambient_ = night_ ? static_cast<float>(options.lighting.night_ambient) : 1.0f;
  headlight_ = static_cast<float>(options.lighting.headlight_intensity);
  fog_ = static_cast<float>(options.lighting.fog_distance);
  light_dir_world_ = Eigen::Vector3f(-0.3f, -0.4f, -1.0f).normalized();
  haze_ = SkyColour(0.0f, false);
  pixel_angle_ = static_cast<float>(1.0 / (camera.K()(0, 0) * S_));
  brightness_ = static_cast<float>(scene.brightness_[frame]);
  read2_ = static_cast<float>(options.sensor.read_noise * options.sensor.read_noise);
  shot2_ = static_cast<float>(options.sensor.shot_noise * options.sensor.shot_noise);
  vignetting_ = static_cast<float>(options.sensor.vignetting);
  cx_ = static_cast<float>(camera.K()(0, 2));
  cy_ = static_cast<float>(camera.K()(1, 2));
  const float cx = cx_, cy = cy_;
  const int w = w_, h = h_;
  r2_corner_ = std::max({cx * cx + cy * cy, (w - 1 - cx) * (w - 1 - cx) + cy * cy,
                         cx * cx + (h - 1 - cy) * (h - 1 - cy),
                         (w - 1 - cx) * (w - 1 - cx) + (h - 1 - cy) * (h - 1 - cy)});
  // One well-mixed key per frame; the noise of a pixel is a pure function of (key, pixel).
  noise_key_ = Hash3(options.seed, 1000 + frame, 0);
  for (const ObjectBox& box : scene.ObjectsAt(t_frame)) {
    FrameObject fo;
    if (ProjectObject(box, origin_d, vehicle_from_world, camera, &fo)) objects_.push_back(fo);
  }
}

void SynthScene::RenderFrame(size_t frame, RenderedFrame* out, bool with_bgr,
                             bool with_clean_bgr) const {
  BIPM_CHECK(frame < timestamps_.size(), "synth: frame ", frame, " out of range");
  FrameRenderer(*this, frame).Render(out, with_bgr, with_clean_bgr);
}

}  // namespace bipm
