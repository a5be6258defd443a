#include "bev/stitch.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.h"

namespace bipm {

FusionPolicy ParseFusionPolicy(const std::string& name) {
  if (name == "latest") return FusionPolicy::kLatest;
  if (name == "best") return FusionPolicy::kBest;
  if (name == "robust") return FusionPolicy::kRobust;
  if (name == "fused") return FusionPolicy::kFused;
  throw Error(Concat("unknown fusion policy '", name, "' (expected latest|best|robust|fused)"));
}

std::string FusionPolicyName(FusionPolicy policy) {
  switch (policy) {
    case FusionPolicy::kLatest:
      return "latest";
    case FusionPolicy::kBest:
      return "best";
    case FusionPolicy::kRobust:
      return "robust";
    case FusionPolicy::kFused:
      return "fused";
  }
  return "?";
}

void StitchOptions::Validate() const { ValidateFields(*this, "stitch"); }

std::string StitchOptions::Describe() const { return FieldsDescribe(*this); }

namespace {

// Dark samples carry sensor noise, saturated ones no ratio information.
constexpr float kMinUsable = 8.0f;
constexpr float kMaxUsable = 247.0f;
// Enough cells for a stable median; more only costs time.
constexpr int kMaxGainCells = 20000;

cv::Mat ToFloat3(const cv::Mat& bgr) {
  if (bgr.type() == CV_32FC3) return bgr;
  BIPM_CHECK(bgr.type() == CV_8UC3, "stitch: view image must be CV_8UC3 or CV_32FC3");
  cv::Mat out;
  bgr.convertTo(out, CV_32FC3);
  return out;
}

double Median(std::vector<float>* values) {
  auto middle = values->begin() + values->size() / 2;
  std::nth_element(values->begin(), middle, values->end());
  return *middle;
}

}  // namespace

bool EstimateExposureGain(const cv::Mat& view, const cv::Mat& view_valid, const cv::Mat& reference,
                          const cv::Mat& reference_valid, int min_cells, double gains[3]) {
  BIPM_CHECK(view.type() == CV_32FC3 && reference.type() == CV_32FC3 &&
                 view.size() == reference.size() && view_valid.size() == view.size() &&
                 reference_valid.size() == view.size(),
             "EstimateExposureGain: inconsistent inputs");
  int common = 0;
  for (int r = 0; r < view.rows; ++r) {
    const uint8_t* a = view_valid.ptr<uint8_t>(r);
    const uint8_t* b = reference_valid.ptr<uint8_t>(r);
    for (int c = 0; c < view.cols; ++c) common += (a[c] && b[c]) ? 1 : 0;
  }
  if (common < min_cells) return false;
  const int step = std::max(1, common / kMaxGainCells);
  std::vector<float> ratios[3];
  int seen = 0;
  for (int r = 0; r < view.rows; ++r) {
    const uint8_t* a = view_valid.ptr<uint8_t>(r);
    const uint8_t* b = reference_valid.ptr<uint8_t>(r);
    const cv::Vec3f* v = view.ptr<cv::Vec3f>(r);
    const cv::Vec3f* ref = reference.ptr<cv::Vec3f>(r);
    for (int c = 0; c < view.cols; ++c) {
      if (!(a[c] && b[c])) continue;
      if (seen++ % step != 0) continue;
      for (int k = 0; k < 3; ++k) {
        const float x = v[c][k], y = ref[c][k];
        if (x < kMinUsable || x > kMaxUsable || y < kMinUsable || y > kMaxUsable) continue;
        ratios[k].push_back(std::log(y / x));
      }
    }
  }
  const size_t needed = static_cast<size_t>(std::max(10, min_cells / (2 * step)));
  for (int k = 0; k < 3; ++k) {
    if (ratios[k].size() < needed) return false;
  }
  for (int k = 0; k < 3; ++k) gains[k] = std::exp(Median(&ratios[k]));
  return true;
}

LabelStitcher::LabelStitcher(int rows, int cols, const StitchOptions& options)
    : rows_(rows), cols_(cols), options_(options) {
  options_.Validate();
  BIPM_CHECK(rows > 0 && cols > 0, "LabelStitcher: empty grid");
  slots_ = options_.policy == FusionPolicy::kRobust || options_.policy == FusionPolicy::kFused
               ? options_.robust_views
               : 1;
  fusion_slots_ = options_.policy == FusionPolicy::kRobust ? options_.fusion_views : 0;
  const size_t needed = static_cast<size_t>(rows) * cols * (slots_ + fusion_slots_);
  std::vector<std::vector<Sample>>& pool = SamplePool();
  // The largest pooled buffer; grown (never shrunk) to what this grid needs.
  auto largest = std::max_element(pool.begin(), pool.end(),
                                  [](const auto& a, const auto& b) { return a.size() < b.size(); });
  if (largest != pool.end()) {
    samples_ = std::move(*largest);
    pool.erase(largest);
  }
  if (samples_.size() < needed) samples_.resize(needed);
  counts_.assign(static_cast<size_t>(rows) * cols, 0);
  fusion_counts_.assign(static_cast<size_t>(rows) * cols, 0);
}

LabelStitcher::~LabelStitcher() {
  // A few buffers per thread: a label builder holds two stitchers at most.
  constexpr size_t kPooled = 3;
  std::vector<std::vector<Sample>>& pool = SamplePool();
  if (!samples_.empty() && pool.size() < kPooled) pool.push_back(std::move(samples_));
}

std::vector<std::vector<LabelStitcher::Sample>>& LabelStitcher::SamplePool() {
  thread_local std::vector<std::vector<Sample>> pool;
  return pool;
}

void LabelStitcher::Insert(int index, const cv::Vec3f& bgr, const cv::Vec3f& vote, float density,
                           uint16_t offset, int32_t bin) {
  Sample* cell = &samples_[static_cast<size_t>(index) * (slots_ + fusion_slots_)];
  stitch_detail::InsertRanked(options_.policy, slots_, cell, &counts_[index],
                              Sample{bgr, vote, density, offset, bin});
  if (fusion_slots_ == 0) return;
  // One bin per frame: the densest views whatever their time bin.
  stitch_detail::InsertRanked(FusionPolicy::kFused, fusion_slots_, cell + slots_,
                              &fusion_counts_[index], Sample{bgr, vote, density, offset, offset});
}

int32_t LabelStitcher::TimeBin(int frame_offset, double time_offset) const {
  return options_.policy == FusionPolicy::kRobust && options_.robust_bin_seconds > 0.0
             ? static_cast<int32_t>(std::floor(time_offset / options_.robust_bin_seconds))
             : frame_offset;
}

void LabelStitcher::DeclareView(int frame_offset, const double gains[3]) {
  BIPM_CHECK(frame_offset >= 0 && frame_offset < kNoProvenance,
             "LabelStitcher: frame offset out of range: ", frame_offset);
  BIPM_CHECK(offsets_.empty() || frame_offset > offsets_.back(),
             "LabelStitcher: views must come in increasing frame offset");
  offsets_.push_back(frame_offset);
  gains_.push_back((gains[0] + gains[1] + gains[2]) / 3.0);
  channel_gains_.emplace_back(gains[0], gains[1], gains[2]);
}

void LabelStitcher::CurrentEstimate(cv::Mat* bgr, cv::Mat* valid) const {
  bgr->create(rows_, cols_, CV_32FC3);
  valid->create(rows_, cols_, CV_8UC1);
  for (int r = 0; r < rows_; ++r) {
    cv::Vec3f* out = bgr->ptr<cv::Vec3f>(r);
    uint8_t* ok = valid->ptr<uint8_t>(r);
    for (int c = 0; c < cols_; ++c) {
      const int index = r * cols_ + c;
      ok[c] = counts_[index] > 0 ? 1 : 0;
      out[c] = ok[c] ? samples_[static_cast<size_t>(index) * (slots_ + fusion_slots_)].bgr
                     : cv::Vec3f(0, 0, 0);
    }
  }
}

void LabelStitcher::Add(const BevView& view) {
  BIPM_CHECK(
      view.bgr.rows == rows_ && view.bgr.cols == cols_ && view.valid.size() == view.bgr.size(),
      "LabelStitcher::Add: view size ", view.bgr.cols, "x", view.bgr.rows,
      " does not match the grid ", cols_, "x", rows_);
  BIPM_CHECK(view.valid.type() == CV_8UC1, "LabelStitcher::Add: valid must be CV_8UC1");
  BIPM_CHECK(view.density.empty() ||
                 (view.density.type() == CV_32FC1 && view.density.size() == view.bgr.size()),
             "LabelStitcher::Add: density must be CV_32FC1 of the grid size");
  BIPM_CHECK(
      view.vote.empty() || (view.vote.type() == CV_32FC3 && view.vote.size() == view.bgr.size()),
      "LabelStitcher::Add: vote must be CV_32FC3 of the grid size");
  BIPM_CHECK(view.frame_offset >= 0 && view.frame_offset < kNoProvenance,
             "LabelStitcher::Add: frame offset out of range: ", view.frame_offset);
  BIPM_CHECK(offsets_.empty() || view.frame_offset > offsets_.back(),
             "LabelStitcher::Add: views must come in increasing frame offset");
  const cv::Mat bgr = ToFloat3(view.bgr);

  double gains[3] = {1.0, 1.0, 1.0};
  if (options_.exposure_compensation && !offsets_.empty()) {
    cv::Mat reference, reference_valid;
    CurrentEstimate(&reference, &reference_valid);
    for (int k = 0; k < 3; ++k) gains[k] = last_gains_[k];
    double estimated[3];
    if (EstimateExposureGain(bgr, view.valid, reference, reference_valid,
                             options_.min_overlap_cells, estimated)) {
      for (int k = 0; k < 3; ++k) {
        gains[k] = std::clamp(estimated[k], 1.0 / options_.max_gain, options_.max_gain);
      }
    }
  }
  for (int k = 0; k < 3; ++k) last_gains_[k] = gains[k];
  const cv::Vec3f gain(static_cast<float>(gains[0]), static_cast<float>(gains[1]),
                       static_cast<float>(gains[2]));

  const auto offset = static_cast<uint16_t>(view.frame_offset);
  const int32_t bin = TimeBin(view.frame_offset, view.time_offset);
  const float min_density = static_cast<float>(options_.min_density);
  for (int r = 0; r < rows_; ++r) {
    const cv::Vec3f* in = bgr.ptr<cv::Vec3f>(r);
    const uint8_t* ok = view.valid.ptr<uint8_t>(r);
    const float* density = view.density.empty() ? nullptr : view.density.ptr<float>(r);
    const cv::Vec3f* vote = view.vote.empty() ? in : view.vote.ptr<cv::Vec3f>(r);
    for (int c = 0; c < cols_; ++c) {
      if (!ok[c]) continue;
      const float d = density ? density[c] : 1.0f;
      if (!(d > 0.0f) || d < min_density) continue;
      const cv::Vec3f value(in[c][0] * gain[0], in[c][1] * gain[1], in[c][2] * gain[2]);
      const cv::Vec3f voted(vote[c][0] * gain[0], vote[c][1] * gain[1], vote[c][2] * gain[2]);
      Insert(r * cols_ + c, value, voted, d, offset, bin);
    }
  }
  offsets_.push_back(view.frame_offset);
  gains_.push_back((gains[0] + gains[1] + gains[2]) / 3.0);
  channel_gains_.emplace_back(gains[0], gains[1], gains[2]);
}

// members[k] gets candidate k: the policy-ranked samples, then the extra
// samples of frames they do not hold.
LabelStitcher::FusedCell LabelStitcher::FuseCell(const Sample* cell, int count, const Sample* extra,
                                                 int extra_count, const Sample** members) const {
  FusedCell out;
  out.bgr = cell[0].bgr;
  out.members = 1;
  int n = 0;
  for (int k = 0; k < count; ++k) members[n++] = &cell[k];
  for (int e = 0; e < extra_count; ++e) {
    bool held = false;
    for (int k = 0; k < count && !held; ++k) held = cell[k].offset == extra[e].offset;
    if (!held) members[n++] = &extra[e];
  }
  out.candidates = n;
  const bool averaging =
      options_.policy == FusionPolicy::kRobust || options_.policy == FusionPolicy::kFused;
  if (!averaging || n < 2) return out;
  auto distance = [](const cv::Vec3f& a, const cv::Vec3f& b) {
    const cv::Vec3f d = a - b;
    return std::abs(d[0]) + std::abs(d[1]) + std::abs(d[2]);
  };
  if (options_.policy == FusionPolicy::kRobust && count > 2) {
    // Density-weighted medoid of the time bins' views: the sample closest
    // (L1) to the weighted majority. A mover or glare seen in a minority of
    // the bins loses.
    double weight[16];
    for (int b = 0; b < count; ++b) {
      weight[b] = options_.vote_density_power == 1.0
                      ? cell[b].density
                      : std::pow(cell[b].density, options_.vote_density_power);
    }
    double best_cost = 0.0;
    for (int a = 0; a < count; ++a) {
      double cost = 0.0;
      for (int b = 0; b < count; ++b) cost += weight[b] * distance(cell[a].vote, cell[b].vote);
      if (a == 0 || cost < best_cost) {
        best_cost = cost;
        out.reference = a;
      }
    }
  }
  const float limit = static_cast<float>(3.0 * options_.consistency_levels);
  // Consistent with the reference: within consistency_levels (mean abs).
  const cv::Vec3f ref = cell[out.reference].vote;
  uint32_t consistent = 0;
  float densest = 0.f;
  for (int k = 0; k < n; ++k) {
    if (distance(members[k]->vote, ref) > limit) continue;
    consistent |= 1u << k;
    densest = std::max(densest, members[k]->density);
  }
  // Density-weighted mean of the consistent views near the best density:
  // coarser views would add blur, not information.
  const float floor = static_cast<float>(options_.fusion_density_ratio) * densest;
  cv::Vec3f sum(0.f, 0.f, 0.f);
  float weight = 0.f;
  out.members = 0;
  for (int k = 0; k < n; ++k) {
    if (!(consistent >> k & 1u) || members[k]->density < floor) continue;
    sum += members[k]->bgr * members[k]->density;
    weight += members[k]->density;
    out.members |= 1u << k;
  }
  out.bgr = sum / weight;
  return out;
}

StitchResult LabelStitcher::Finish() const {
  StitchResult result;
  result.label = cv::Mat(rows_, cols_, CV_8UC3, cv::Scalar::all(0));
  result.coverage = cv::Mat(rows_, cols_, CV_8UC1, cv::Scalar::all(0));
  result.provenance = cv::Mat(rows_, cols_, CV_16UC1, cv::Scalar::all(kNoProvenance));
  result.density = cv::Mat(rows_, cols_, CV_32FC1, cv::Scalar::all(0));
  result.offsets = offsets_;
  result.gains = gains_;
  std::vector<uint8_t> used(offsets_.empty() ? 0 : offsets_.back() + 1, 0);
  int64_t covered = 0;
  double density_sum = 0.0;
  for (int r = 0; r < rows_; ++r) {
    cv::Vec3b* label = result.label.ptr<cv::Vec3b>(r);
    uint8_t* coverage = result.coverage.ptr<uint8_t>(r);
    uint16_t* provenance = result.provenance.ptr<uint16_t>(r);
    float* density = result.density.ptr<float>(r);
    for (int c = 0; c < cols_; ++c) {
      const int index = r * cols_ + c;
      const int count = counts_[index];
      if (count == 0) continue;
      const Sample* cell = &samples_[static_cast<size_t>(index) * (slots_ + fusion_slots_)];
      const Sample* members[32];
      const FusedCell fused = FuseCell(cell, count, cell + slots_, fusion_counts_[index], members);
      const Sample& s = cell[fused.reference];
      label[c] = cv::Vec3b(cv::saturate_cast<uint8_t>(fused.bgr[0]),
                           cv::saturate_cast<uint8_t>(fused.bgr[1]),
                           cv::saturate_cast<uint8_t>(fused.bgr[2]));
      coverage[c] = 255;
      provenance[c] = s.offset;
      density[c] = s.density;
      for (int k = 0; k < fused.candidates; ++k) {
        if (fused.members >> k & 1u) used[members[k]->offset] = 1;
      }
      ++covered;
      density_sum += s.density;
    }
  }
  for (uint8_t u : used) result.frames_used += u;
  result.coverage_fraction = static_cast<double>(covered) / (static_cast<double>(rows_) * cols_);
  result.mean_density = covered > 0 ? density_sum / covered : 0.0;
  return result;
}

}  // namespace bipm
