#include "synth/world.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/error.h"
#include "synth/synth_random.h"

namespace bipm {
namespace {

const Eigen::Vector3f kWhite(0.86f, 0.88f, 0.88f);   // BGR
const Eigen::Vector3f kYellow(0.12f, 0.70f, 0.86f);  // BGR
const Eigen::Vector3f kCycleGreen(0.22f, 0.42f, 0.20f);

RoadMarking Rect(const std::string& name, double s0, double s1, double d0, double d1,
                 const Eigen::Vector3f& colour, bool paint = true) {
  RoadMarking m;
  m.shape = RoadMarking::Shape::kRect;
  m.paint = paint;
  m.colour_bgr = colour;
  m.s_min = static_cast<float>(std::min(s0, s1));
  m.s_max = static_cast<float>(std::max(s0, s1));
  m.d_min = static_cast<float>(std::min(d0, d1));
  m.d_max = static_cast<float>(std::max(d0, d1));
  m.name = name;
  return m;
}

RoadMarking Polygon(const std::string& name, std::vector<Eigen::Vector2f> points,
                    const Eigen::Vector3f& colour) {
  RoadMarking m;
  m.shape = RoadMarking::Shape::kPolygon;
  m.colour_bgr = colour;
  m.s_min = m.d_min = 1e30f;
  m.s_max = m.d_max = -1e30f;
  for (const auto& p : points) {
    m.s_min = std::min(m.s_min, p.x());
    m.s_max = std::max(m.s_max, p.x());
    m.d_min = std::min(m.d_min, p.y());
    m.d_max = std::max(m.d_max, p.y());
  }
  m.polygon = std::move(points);
  m.name = name;
  return m;
}

// A straight stroke of the given width from (s0, d0) to (s1, d1).
RoadMarking Stroke(const std::string& name, double s0, double d0, double s1, double d1,
                   double width, const Eigen::Vector3f& colour) {
  Eigen::Vector2f a(s0, d0), b(s1, d1);
  Eigen::Vector2f dir = (b - a).normalized();
  Eigen::Vector2f n(-dir.y(), dir.x());
  n *= static_cast<float>(width / 2);
  return Polygon(name, {a + n, b + n, b - n, a - n}, colour);
}

void AddDashes(std::vector<RoadMarking>* out, const std::string& name, double s_from, double s_to,
               double d, double width, double mark, double gap,
               const std::vector<std::pair<double, double>>& skip, const Eigen::Vector3f& colour) {
  for (double s = s_from; s + mark <= s_to; s += mark + gap) {
    bool skipped = false;
    for (const auto& [a, b] : skip) skipped |= s + mark > a && s < b;
    if (!skipped) out->push_back(Rect(name, s, s + mark, d - width / 2, d + width / 2, colour));
  }
}

}  // namespace

NoiseTile::NoiseTile(uint64_t seed, int size_log2) {
  const int n = 1 << size_log2;
  std::vector<float> base(static_cast<size_t>(n) * n, 0.f);
  // White grain plus smooth octaves with lattice spacings 4..256 texels.
  const int spacings[] = {4, 16, 64, 256};
  const float amplitudes[] = {0.40f, 0.30f, 0.25f, 0.20f};
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      float v = 0.55f * HashSigned(seed, 1, static_cast<uint64_t>(y) * n + x);
      for (int o = 0; o < 4; ++o) {
        const int sp = std::min(spacings[o], n), cells = n / sp;
        const float fx = (x + 0.5f) / sp - 0.5f, fy = (y + 0.5f) / sp - 0.5f;
        const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
        float tx = fx - x0, ty = fy - y0;
        tx = tx * tx * (3 - 2 * tx);
        ty = ty * ty * (3 - 2 * ty);
        auto lattice = [&](int i, int j) {
          const int ii = (i % cells + cells) % cells, jj = (j % cells + cells) % cells;
          return HashSigned(seed, 10 + o, static_cast<uint64_t>(jj) * cells + ii);
        };
        const float top = lattice(x0, y0) * (1 - tx) + lattice(x0 + 1, y0) * tx;
        const float bottom = lattice(x0, y0 + 1) * (1 - tx) + lattice(x0 + 1, y0 + 1) * tx;
        v += amplitudes[o] * (top * (1 - ty) + bottom * ty);
      }
      base[static_cast<size_t>(y) * n + x] = v;
    }
  }
  levels_.push_back(std::move(base));
  sizes_.push_back(n);
  while (sizes_.back() > 1) {
    const int m = sizes_.back() / 2;
    const auto& prev = levels_.back();
    std::vector<float> next(static_cast<size_t>(m) * m);
    for (int y = 0; y < m; ++y) {
      for (int x = 0; x < m; ++x) {
        const size_t i = static_cast<size_t>(2 * y) * (2 * m) + 2 * x;
        next[static_cast<size_t>(y) * m + x] =
            0.25f * (prev[i] + prev[i + 1] + prev[i + 2 * m] + prev[i + 2 * m + 1]);
      }
    }
    levels_.push_back(std::move(next));
    sizes_.push_back(m);
  }
}

float NoiseTile::Bilinear(int level, float u, float v) const {
  const int n = sizes_[level];
  const float scale = 1.0f / static_cast<float>(1 << level);
  const float fu = u * scale - 0.5f, fv = v * scale - 0.5f;
  const float flu = std::floor(fu), flv = std::floor(fv);
  const float a = fu - flu, b = fv - flv;
  const int mask = n - 1;
  // Wrap through int64 so huge coordinates never overflow.
  const int x0 = static_cast<int>(static_cast<int64_t>(flu) & mask), x1 = (x0 + 1) & mask;
  const int y0 = static_cast<int>(static_cast<int64_t>(flv) & mask), y1 = (y0 + 1) & mask;
  const float* t = levels_[level].data();
  const float top = t[y0 * n + x0] * (1 - a) + t[y0 * n + x1] * a;
  const float bottom = t[y1 * n + x0] * (1 - a) + t[y1 * n + x1] * a;
  return top * (1 - b) + bottom * b;
}

float NoiseTile::Sample(float u, float v, float level) const {
  const int top = static_cast<int>(sizes_.size()) - 1;
  if (!(level > 0)) return Bilinear(0, u, v);
  if (level >= top) return levels_[top][0];
  const int l0 = static_cast<int>(level);
  const float f = level - l0;
  return Bilinear(l0, u, v) * (1 - f) + Bilinear(l0 + 1, u, v) * f;
}

SynthWorld::SynthWorld(const SynthOptions& options, const RoadLayout& layout)
    : layout_(layout),
      lane_width_(options.road.lane_width),
      asphalt_albedo_(static_cast<float>(options.road.asphalt_albedo)),
      texture_contrast_(static_cast<float>(options.road.texture_contrast)),
      seed_(options.seed),
      noise_(options.seed ^ 0x5eed0f7e47u) {
  const double D = std::max(layout.drive_length, 1.0);
  const double R = options.road.curve_radius;
  const double arc1 = std::min(0.15 * D, 0.9 * R), arc2 = std::min(0.16 * D, 0.8 * R);
  // Straight (the start) | left curve | straight (the stop, the crossing) | right curve | straight.
  std::vector<std::pair<double, double>> segments = {{60.0 + 0.12 * D, 0.0},
                                                     {arc1, -1.0 / R},
                                                     {0.62 * D - 0.12 * D - arc1, 0.0},
                                                     {arc2, 1.0 / R},
                                                     {0.5 * D + 300.0, 0.0}};
  segments[2].first = std::max(segments[2].first, 5.0);
  // s = 0 (where the drive starts) is the world origin.
  const double h0 = options.road.start_heading;
  road_ = std::make_unique<RoadCentreline>(-60.0, -60.0 * std::cos(h0), -60.0 * std::sin(h0), h0,
                                           segments);
  if (options.road.slope) {
    const double s_a = options.road.slope_start_fraction * D;
    road_->SetSlope(s_a, s_a + options.road.slope_length, options.road.slope_grade);
  }
  if (options.road.markings) AddMarkings(options);
  IndexMarkings();
}

int SynthWorld::AddGlyph(const std::string& text) {
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double scale = 4.0;
  const int thickness = 14;
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, font, scale, thickness, &baseline);
  cv::Mat canvas(size.height + baseline + 2 * thickness, size.width + 2 * thickness, CV_8UC1,
                 cv::Scalar(0));
  cv::putText(canvas, text, cv::Point(thickness, size.height + thickness), font, scale,
              cv::Scalar(255), thickness, cv::LINE_8);
  // Crop to the ink so the marking's bounds are the letters'.
  std::vector<cv::Point> ink;
  cv::findNonZero(canvas, ink);
  glyphs_.push_back(canvas(cv::boundingRect(ink)).clone());
  return static_cast<int>(glyphs_.size()) - 1;
}

void SynthWorld::AddMarkings(const SynthOptions& options) {
  const double W = lane_width_, D = std::max(layout_.drive_length, 1.0);
  const double s0 = road_->s_begin(), s1 = road_->s_end();
  const double line = layout_.stop_s + 7.0;  // stop line, 7 m ahead of the camera at the stop
  const double cross0 = line + 2.0, cross1 = line + 5.0;
  const double left_edge = -2 * W, cycle_outer = -2 * W - 1.5, right_edge = W + 0.3;
  std::vector<RoadMarking>& m = markings_;

  // Surfaces first: paint is drawn over them.
  m.push_back(Rect("cycle_lane_surface", 0.05 * D, 0.05 * D + std::max(0.25 * D, 20.0), cycle_outer,
                   left_edge, kCycleGreen, false));
  std::mt19937_64 rng(options.seed * 7919 + 17);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int i = 0; i < 6; ++i) {
    const double s = -10 + unit(rng) * (D + 80), d = -2 * W + unit(rng) * (3 * W - 1);
    const double ls = 0.8 + 2.5 * unit(rng), ld = 0.6 + 1.2 * unit(rng);
    m.push_back(Rect("repair_patch", s, s + ls, d, d + ld,
                     Eigen::Vector3f::Constant(0.62f * asphalt_albedo_), false));
  }

  // Longitudinal lines.
  const std::vector<std::pair<double, double>> crossing = {{line - 0.5, cross1 + 0.5}};
  AddDashes(&m, "lane_line_dashed", s0, s1, -W, 0.10, 3.0, 6.0, crossing, kWhite);
  const double dbl0 = line - 40.0, dbl1 = line + 30.0;
  AddDashes(&m, "centre_line_dashed", s0, dbl0, 0.0, 0.10, 4.0, 2.0, {}, kWhite);
  AddDashes(&m, "centre_line_dashed", dbl1, s1, 0.0, 0.10, 4.0, 2.0, {}, kWhite);
  for (double d : {-0.125, 0.125}) {
    m.push_back(Rect("centre_line_double", dbl0, line - 0.5, d - 0.05, d + 0.05, kWhite));
    m.push_back(Rect("centre_line_double", cross1 + 0.5, dbl1, d - 0.05, d + 0.05, kWhite));
  }
  m.push_back(
      Rect("cycle_lane_line", s0, line - 0.5, left_edge - 0.075, left_edge + 0.075, kWhite));
  m.push_back(
      Rect("cycle_lane_line", cross1 + 0.5, s1, left_edge - 0.075, left_edge + 0.075, kWhite));
  m.push_back(Rect("edge_line", s0, s1, right_edge - 0.25, right_edge - 0.15, kWhite));

  // Stop line, pedestrian crossing, zig-zags.
  m.push_back(Rect("stop_line", line, line + 0.3, left_edge, 0.0, kWhite));
  for (double d = cycle_outer + 0.2; d + 0.5 <= right_edge - 0.2; d += 1.0) {
    m.push_back(Rect("crossing_stripe", cross0, cross1, d, d + 0.5, kWhite));
  }
  for (const double base : {left_edge + 0.35, -0.45}) {
    for (const auto& [a, b] : {std::pair<double, double>{line - 16.0, line - 1.0},
                               std::pair<double, double>{cross1 + 1.0, cross1 + 16.0}}) {
      int k = 0;
      for (double s = a; s + 2.0 <= b + 1e-9; s += 2.0, ++k) {
        const double da = base + (k % 2 ? 0.25 : -0.25), db = base + (k % 2 ? -0.25 : 0.25);
        m.push_back(Stroke("zig_zag", s, da, s + 2.0, db, 0.10, kWhite));
      }
    }
  }

  // Arrows on the approach, in both of the drive's lanes.
  for (double d : {inner_lane_d(), kerbside_lane_d()}) {
    const double sc = line - 28.0;
    m.push_back(Rect("arrow", sc - 3.0, sc + 1.0, d - 0.08, d + 0.08, kWhite));
    m.push_back(
        Polygon("arrow", {{sc + 1.0f, d - 0.36f}, {sc + 3.0f, d}, {sc + 1.0f, d + 0.36f}}, kWhite));
  }

  // Words: elongated along the road as real road text is.
  auto add_word = [&](const std::string& text, double s_near, double d_centre, double width,
                      double length, const Eigen::Vector3f& colour) {
    RoadMarking g = Rect("word_" + text, s_near, s_near + length, d_centre - width / 2,
                         d_centre + width / 2, colour);
    g.shape = RoadMarking::Shape::kGlyph;
    g.glyph = AddGlyph(text);
    m.push_back(g);
  };
  add_word("SLOW", 0.08 * D, kerbside_lane_d(), 2.4, 2.0, kWhite);
  add_word("BUS STOP", line + 35.0, kerbside_lane_d(), 3.0, 1.6, kYellow);

  // Give-way line (double dashed) and triangle across the oncoming lane.
  const double gw = 0.88 * D + 10.0;
  for (double sl : {gw, gw + 0.5}) {
    for (double d = 0.25; d + 0.6 <= right_edge - 0.3; d += 0.9) {
      m.push_back(Rect("give_way_line", sl, sl + 0.2, d, d + 0.6, kWhite));
    }
  }
  const double tc = oncoming_lane_d();
  m.push_back(Polygon("give_way_triangle",
                      {{gw + 2.0f, tc - 0.7f}, {gw + 2.0f, tc + 0.7f}, {gw + 5.75f, tc}}, kWhite));
}

void SynthWorld::SetMarkings(std::vector<RoadMarking> markings) {
  markings_ = std::move(markings);
  IndexMarkings();
}

void SynthWorld::IndexMarkings() {
  bucket_s0_ = std::floor(road_->s_begin()) - 1.0;
  buckets_s_ = static_cast<int>(std::ceil(road_->s_end() - bucket_s0_)) + 2;
  std::vector<std::vector<uint32_t>> lists(static_cast<size_t>(buckets_s_) * kBucketsD);
  auto d_bucket = [](double d) {
    return std::clamp(static_cast<int>(std::floor((d - kBucketD0) / kBucketDStep)), 0,
                      kBucketsD - 1);
  };
  for (size_t i = 0; i < markings_.size(); ++i) {
    const RoadMarking& m = markings_[i];
    BIPM_CHECK(m.shape != RoadMarking::Shape::kGlyph ||
                   (m.glyph >= 0 && m.glyph < static_cast<int>(glyphs_.size())),
               "road marking '", m.name, "' has no glyph");
    const int b0 =
        std::clamp(static_cast<int>(std::floor(m.s_min - bucket_s0_)), 0, buckets_s_ - 1);
    const int b1 =
        std::clamp(static_cast<int>(std::floor(m.s_max - bucket_s0_)), 0, buckets_s_ - 1);
    const int c0 = d_bucket(m.d_min), c1 = d_bucket(m.d_max);
    for (int b = b0; b <= b1; ++b) {
      for (int c = c0; c <= c1; ++c) {
        lists[static_cast<size_t>(b) * kBucketsD + c].push_back(static_cast<uint32_t>(i));
      }
    }
  }
  bucket_begin_.assign(1, 0);
  bucket_items_.clear();
  for (const auto& list : lists) {
    bucket_items_.insert(bucket_items_.end(), list.begin(), list.end());
    bucket_begin_.push_back(static_cast<uint32_t>(bucket_items_.size()));
  }
}

bool SynthWorld::Inside(const RoadMarking& m, float s, float d) const {
  if (s < m.s_min || s >= m.s_max || d < m.d_min || d >= m.d_max) return false;
  switch (m.shape) {
    case RoadMarking::Shape::kRect:
      return true;
    case RoadMarking::Shape::kPolygon: {
      float sign = 0;
      const size_t n = m.polygon.size();
      for (size_t i = 0; i < n; ++i) {
        const Eigen::Vector2f& a = m.polygon[i];
        const Eigen::Vector2f& b = m.polygon[(i + 1) % n];
        const float cross = (b.x() - a.x()) * (d - a.y()) - (b.y() - a.y()) * (s - a.x());
        if (cross == 0) continue;
        if (sign == 0) sign = cross;
        if ((cross > 0) != (sign > 0)) return false;
      }
      return true;
    }
    case RoadMarking::Shape::kGlyph: {
      const cv::Mat& g = glyphs_[m.glyph];
      // Row 0 is the far end (largest s), columns run left to right (d).
      const int row =
          std::min(g.rows - 1, static_cast<int>((m.s_max - s) / (m.s_max - m.s_min) * g.rows));
      const int col =
          std::min(g.cols - 1, static_cast<int>((d - m.d_min) / (m.d_max - m.d_min) * g.cols));
      return g.at<uint8_t>(row, col) > 127;
    }
  }
  return false;
}

double SynthWorld::SurfaceZ(double x, double y) const {
  if (!road_->has_slope()) return 0.0;
  return road_->Elevation(road_->ToCurvilinear(x, y).x());
}

GroundSample SynthWorld::Shade(double x, double y, float footprint) const {
  const Eigen::Vector2d sd = road_->ToCurvilinear(x, y);
  return Compose(Material(sd.x(), sd.y()), Texture(x, y, footprint));
}

Eigen::Vector2f SynthWorld::Texture(double x, double y, float footprint) const {
  // World metres; fine grain at 1 cm per texel, blotches at 0.3 m per texel
  // on rotated axes so that the two never line up.
  const float fx = static_cast<float>(x), fy = static_cast<float>(y);
  const float level = std::log2(std::max(footprint, 1e-6f) * 100.0f);
  const float fine = noise_.Sample(fx * 100.0f, fy * 100.0f, level);
  const float coarse =
      noise_.Sample((0.8f * fx + 0.6f * fy) * 3.3333f, (-0.6f * fx + 0.8f * fy) * 3.3333f,
                    level - 5.0589f);  // log2(100 / 3.3333)
  return {fine, coarse};
}

GroundSample SynthWorld::Compose(const SurfaceMaterial& m, const Eigen::Vector2f& t) {
  GroundSample out;
  out.paint = m.paint;
  out.albedo_bgr = (m.base_bgr * (1.0f + m.fine_weight * t.x() + m.coarse_weight * t.y()))
                       .cwiseMax(0.0f)
                       .cwiseMin(1.0f);
  return out;
}

bool SynthWorld::UniformMaterial(double s_min, double s_max, double d_min, double d_max,
                                 SurfaceMaterial* out) const {
  const int bucket_s = static_cast<int>(std::floor(s_min - bucket_s0_));
  if (bucket_s < 0 || bucket_s >= buckets_s_ ||
      bucket_s != static_cast<int>(std::floor(s_max - bucket_s0_))) {
    return false;
  }
  const int bucket_d = std::clamp(static_cast<int>(std::floor((d_min - kBucketD0) / kBucketDStep)),
                                  0, kBucketsD - 1);
  if (bucket_d != std::clamp(static_cast<int>(std::floor((d_max - kBucketD0) / kBucketDStep)), 0,
                             kBucketsD - 1)) {
    return false;
  }
  const size_t bucket = static_cast<size_t>(bucket_s) * kBucketsD + bucket_d;
  if (bucket_begin_[bucket] != bucket_begin_[bucket + 1]) return false;
  // Bands of the cross-section as in Material(): 0 verge, 1 paving, 2 kerb,
  // 3 asphalt, 4 kerb, 5 paving, 6 verge (paving varies slab by slab).
  const double W = lane_width_;
  const double left = -2 * W - 1.5, right = W + 0.3;
  auto band = [&](double d) {
    if (d >= left && d <= right) return 3;
    if (d >= left - 0.25 && d <= right + 0.25) return d < left ? 2 : 4;
    if (d >= left - 3.25 && d <= right + 3.25) return d < left ? 1 : 5;
    return d < left ? 0 : 6;
  };
  const int b = band(d_min);
  if (b == 1 || b == 5 || b != band(d_max)) return false;
  *out = Material(0.5 * (s_min + s_max), 0.5 * (d_min + d_max));
  return true;
}

SurfaceMaterial SynthWorld::Material(double s, double d) const {
  SurfaceMaterial out;
  const double W = lane_width_;
  const double left_carriageway = -2 * W - 1.5, right_carriageway = W + 0.3;
  if (d >= left_carriageway && d <= right_carriageway) {
    const float a = asphalt_albedo_;
    out.base_bgr = Eigen::Vector3f(1.03f * a, a, 0.97f * a);
    out.fine_weight = 0.9f * texture_contrast_;
    out.coarse_weight = 0.6f * texture_contrast_;
  } else if (d >= left_carriageway - 0.25 && d <= right_carriageway + 0.25) {
    out.base_bgr = Eigen::Vector3f(0.58f, 0.58f, 0.57f);  // kerb stones
    out.fine_weight = 0.25f;
    out.coarse_weight = 0.1f;
  } else if (d >= left_carriageway - 3.25 && d <= right_carriageway + 3.25) {
    // Paving slabs of 0.6 m with darker joints, aligned with the road.
    const double ps = s / 0.6, pd = d / 0.6;
    const double fs = ps - std::floor(ps), fd = pd - std::floor(pd);
    const float slab =
        0.44f +
        0.08f * HashSigned(seed_, 3,
                           static_cast<uint64_t>(static_cast<int64_t>(std::floor(ps)) * 131 +
                                                 static_cast<int64_t>(std::floor(pd))));
    const bool joint = fs < 0.025 || fd < 0.025;
    const float a = joint ? 0.28f : slab;
    out.base_bgr = Eigen::Vector3f(0.97f * a, a, 1.02f * a);
    out.fine_weight = joint ? 0.0f : 0.15f;
  } else {
    out.base_bgr = Eigen::Vector3f(0.10f, 0.27f, 0.15f);  // verge
    out.fine_weight = 0.35f;
    out.coarse_weight = 0.5f;
  }
  const float fs = static_cast<float>(s), fd = static_cast<float>(d);
  const int bucket_s = static_cast<int>(std::floor(s - bucket_s0_));
  if (bucket_s >= 0 && bucket_s < buckets_s_) {
    const int bucket_d =
        std::clamp(static_cast<int>(std::floor((d - kBucketD0) / kBucketDStep)), 0, kBucketsD - 1);
    const size_t bucket = static_cast<size_t>(bucket_s) * kBucketsD + bucket_d;
    for (uint32_t k = bucket_begin_[bucket]; k < bucket_begin_[bucket + 1]; ++k) {
      const RoadMarking& m = markings_[bucket_items_[k]];
      if (!Inside(m, fs, fd)) continue;
      if (m.paint) {
        out.paint = true;
        out.base_bgr = m.colour_bgr;
        out.fine_weight = out.coarse_weight = 0.15f * texture_contrast_;
      } else {
        // Surfaces recolour the asphalt and keep its texture.
        out.base_bgr = out.base_bgr.cwiseProduct(m.colour_bgr) / asphalt_albedo_;
      }
    }
  }
  return out;
}

}  // namespace bipm
