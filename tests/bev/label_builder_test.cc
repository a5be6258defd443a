#include "bev/label_builder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <memory>
#include <vector>

#include "bev/bev_test_util.h"
#include "bev/homography.h"
#include "bev/sampler.h"
#include "bev/sampling_map.h"
#include "bev/stitch.h"
#include "core/error.h"

namespace bipm {
namespace {

// A drive of `frames` frames 0.55 m apart along a gentle left curve, rendered
// by the test ray caster (independent of lib/bev), with a different exposure
// per frame so that compensation has work to do.
struct Drive {
  std::shared_ptr<const CameraModel> camera;
  std::vector<Pose> vehicle_j_from_vehicle_i;
  std::vector<cv::Mat> images;
  std::vector<RawPyramid> pyramids;
};

double Exposure(int frame) { return 1.0 + 0.15 * std::sin(0.7 * frame); }

const Drive& TestDrive() {
  static const Drive* drive = [] {
    auto* d = new Drive;
    d->camera = testing::MakeLutCamera(*testing::MakeTestCamera(testing::TestBarrel()));
    const int frames = 30;
    for (int j = 0; j < frames; ++j) {
      const double yaw = -0.004 * j;
      const Pose i_from_j = PoseFromXyzRpy({0.55 * j, 0.001 * j * j, 0.0, 0.0, 0.0, yaw});
      d->vehicle_j_from_vehicle_i.push_back(i_from_j.inverse());
      cv::Mat image =
          testing::RenderRoad(*d->camera, i_from_j, testing::TestPlane(), /*supersample=*/1);
      const double exposure = Exposure(j);
      image.convertTo(image, CV_8UC3, exposure);
      d->images.push_back(image);
    }
    for (const cv::Mat& image : d->images) d->pyramids.emplace_back(image, 7);
    return d;
  }();
  return *drive;
}

std::vector<LabelCandidate> Candidates(const Drive& d, int missing = -1) {
  std::vector<LabelCandidate> out;
  for (size_t j = 0; j < d.images.size(); ++j) {
    LabelCandidate c;
    c.frame_offset = static_cast<int>(j);
    c.time_offset = j / 16.0;
    c.vehicle_j_from_vehicle_i = d.vehicle_j_from_vehicle_i[j];
    c.pyramid = static_cast<int>(j) == missing ? nullptr : &d.pyramids[j];
    out.push_back(c);
  }
  return out;
}

// Vote samples (StitchOptions::vote_scale) of one candidate over the whole
// grid: every row mapped, every cell's vote footprint sampled.
cv::Mat VoteImage(const BevMapper& mapper, const LabelCandidate& c, float vote_scale) {
  const BevGrid& grid = mapper.grid();
  const Eigen::Matrix3d h = ImageJFromBevI(mapper.camera(), mapper.vehicle_from_camera(),
                                           mapper.plane(), grid, c.vehicle_j_from_vehicle_i);
  const bool above =
      CameraAbovePlane(mapper.vehicle_from_camera(), mapper.plane(), c.vehicle_j_from_vehicle_i);
  std::vector<std::vector<float>> xs(grid.rows(), std::vector<float>(grid.cols()));
  std::vector<std::vector<float>> ys = xs;
  for (int r = 0; r < grid.rows(); ++r)
    mapper.MapRow(h, above, r, 0, grid.cols(), xs[r].data(), ys[r].data(), nullptr);
  const PyramidSampler sampler(*c.pyramid);
  cv::Mat vote(grid.rows(), grid.cols(), CV_32FC3, cv::Scalar::all(0));
  for (int r = 0; r < grid.rows(); ++r) {
    const bool up = r > 0, down = r + 1 < grid.rows();
    for (int c0 = 0; c0 < grid.cols(); ++c0) {
      float density;
      cv::Vec4f footprint, vote_footprint;
      if (mapper.FinishCell(xs[r].data(), ys[r].data(), up ? xs[r - 1].data() : nullptr,
                            up ? ys[r - 1].data() : nullptr, down ? xs[r + 1].data() : nullptr,
                            down ? ys[r + 1].data() : nullptr, c0, &density, &footprint, vote_scale,
                            &vote_footprint) != CellStatus::kValid)
        continue;
      float acc[3] = {0.f, 0.f, 0.f};
      sampler.Sample(xs[r][c0], ys[r][c0], vote_footprint, acc);
      vote.at<cv::Vec3f>(r, c0) = cv::Vec3f(acc[0], acc[1], acc[2]);
    }
  }
  return vote;
}

// The reference: every candidate mapped and sampled over the whole grid, fused by LabelStitcher.
StitchResult Reference(const BevMapper& mapper, const std::vector<LabelCandidate>& candidates,
                       const StitchOptions& options) {
  const BevGrid& grid = mapper.grid();
  LabelStitcher stitcher(grid.rows(), grid.cols(), options);
  SampleOptions sample;
  sample.output_depth = CV_32F;
  for (const LabelCandidate& c : candidates) {
    if (c.pyramid == nullptr) continue;
    const BevSamplingMap map = mapper.MapPair(c.vehicle_j_from_vehicle_i);
    cv::Mat bev;
    SampleBev(*c.pyramid, map, &bev, sample);
    BevView view;
    view.frame_offset = c.frame_offset;
    view.time_offset = c.time_offset;
    view.bgr = bev;
    view.valid = map.valid;
    view.density = map.density;
    if (options.vote_scale > 1.0)
      view.vote = VoteImage(mapper, c, static_cast<float>(options.vote_scale));
    stitcher.Add(view);
  }
  return stitcher.Finish();
}

int CountDifferent(const cv::Mat& a, const cv::Mat& b) {
  EXPECT_EQ(a.size(), b.size());
  EXPECT_EQ(a.type(), b.type());
  cv::Mat diff = a != b;
  if (diff.channels() > 1) diff = diff.reshape(1);
  return cv::countNonZero(diff);
}

BevMapper MakeMapper(const Drive& d) {
  cv::Mat ego = cv::Mat::zeros(d.camera->height(), d.camera->width(), CV_8UC1);
  ego.rowRange(228, 240).setTo(255);  // a bonnet, so the ego test is exercised
  return BevMapper(d.camera, Pose::Identity(), testing::TestPlane(), testing::TestGrid(), ego);
}

TEST(RowColumnRange, ContainsEveryCellWithARawPosition) {
  const Drive& d = TestDrive();
  const BevMapper mapper = MakeMapper(d);
  const BevGrid& grid = mapper.grid();
  int rows_seen = 0;
  for (size_t j = 0; j < d.images.size(); j += 3) {
    const Pose& pose = d.vehicle_j_from_vehicle_i[j];
    const BevSamplingMap map = mapper.MapPair(pose);
    const Eigen::Matrix3d h =
        ImageJFromBevI(mapper.camera(), mapper.vehicle_from_camera(), mapper.plane(), grid, pose);
    const bool above = CameraAbovePlane(mapper.vehicle_from_camera(), mapper.plane(), pose);
    for (int r = 0; r < grid.rows(); ++r) {
      int c0 = 0, c1 = 0;
      const bool any = mapper.RowColumnRange(h, above, r, &c0, &c1);
      int first = -1, last = -1;
      for (int c = 0; c < grid.cols(); ++c) {
        const auto status = static_cast<CellStatus>(map.status.at<uint8_t>(r, c));
        if (status == CellStatus::kBehindCamera || status == CellStatus::kOutsideLens) continue;
        if (first < 0) first = c;
        last = c;
      }
      if (first < 0) continue;
      ++rows_seen;
      ASSERT_TRUE(any) << "frame " << j << " row " << r;
      EXPECT_LE(c0, first) << "frame " << j << " row " << r;
      EXPECT_GT(c1, last) << "frame " << j << " row " << r;
      // Tight: the LUT camera's table is the undistorted image, so the range
      // is the exact one widened by the 2 columns against rounding.
      EXPECT_GE(c0, first - 3) << "frame " << j << " row " << r;
      EXPECT_LE(c1, last + 4) << "frame " << j << " row " << r;
    }
  }
  EXPECT_GT(rows_seen, 500);
}

class BuildLabelPolicies : public ::testing::TestWithParam<FusionPolicy> {};

TEST_P(BuildLabelPolicies, BitIdenticalToFullGridReferenceWithoutCompensation) {
  const Drive& d = TestDrive();
  const BevMapper mapper = MakeMapper(d);
  StitchOptions options;
  options.policy = GetParam();
  options.exposure_compensation = false;
  options.robust_bin_seconds = 0.2;
  for (const double vote_scale : {1.0, 4.0}) {
    options.vote_scale = vote_scale;
    for (int missing : {-1, 7}) {
      SCOPED_TRACE(::testing::Message() << "vote_scale " << vote_scale << " missing " << missing);
      const auto candidates = Candidates(d, missing);
      const StitchResult expected = Reference(mapper, candidates, options);
      LabelBuildStats stats;
      const StitchResult actual = BuildLabel(mapper, candidates, options, &stats);
      EXPECT_EQ(CountDifferent(actual.label, expected.label), 0);
      EXPECT_EQ(CountDifferent(actual.coverage, expected.coverage), 0);
      EXPECT_EQ(CountDifferent(actual.provenance, expected.provenance), 0);
      EXPECT_EQ(CountDifferent(actual.density, expected.density), 0);
      EXPECT_EQ(actual.frames_used, expected.frames_used);
      EXPECT_EQ(actual.offsets, expected.offsets);
      EXPECT_DOUBLE_EQ(actual.coverage_fraction, expected.coverage_fraction);
      EXPECT_GT(actual.coverage_fraction, 0.5);
      EXPECT_GT(actual.frames_used, 10);
      const int64_t full =
          static_cast<int64_t>(candidates.size()) * mapper.grid().rows() * mapper.grid().cols();
      const int64_t covered = cv::countNonZero(expected.coverage);
      if (GetParam() == FusionPolicy::kLatest) {
        // The point of the builder: latest maps each cell about once.
        EXPECT_LT(stats.cells_mapped, full / 5) << stats.cells_mapped << " of " << full;
        EXPECT_EQ(stats.samples, covered);
      } else {
        EXPECT_LT(stats.cells_mapped, full);
        // A vote sample besides each kept sample (ranked policies, vote_scale > 1).
        const int per_kept = vote_scale > 1.0 && GetParam() != FusionPolicy::kBest ? 2 : 1;
        EXPECT_LE(stats.samples,
                  covered * (options.robust_views + options.fusion_views) * per_kept);
      }
    }
  }
}

TEST_P(BuildLabelPolicies, CompensatedLabelMatchesReferenceClosely) {
  const Drive& d = TestDrive();
  const BevMapper mapper = MakeMapper(d);
  StitchOptions options;
  options.policy = GetParam();
  options.min_overlap_cells = 200;
  const auto candidates = Candidates(d);
  const StitchResult expected = Reference(mapper, candidates, options);
  LabelBuildStats stats;
  const StitchResult actual = BuildLabel(mapper, candidates, options, &stats);
  EXPECT_GE(stats.lattice_stride, 1);
  ASSERT_EQ(actual.gains.size(), expected.gains.size());
  // The per-frame exposures differ by up to 30 %: the gains must undo them,
  // as well as the full-grid estimate does.
  double worst = 0.0, worst_reference = 0.0;
  for (size_t k = 0; k < actual.gains.size(); ++k) {
    const double truth = Exposure(0) / Exposure(static_cast<int>(k));
    worst = std::max(worst, std::abs(actual.gains[k] / truth - 1.0));
    worst_reference = std::max(worst_reference, std::abs(expected.gains[k] / truth - 1.0));
  }
  std::cout << "worst relative gain error: lattice " << worst << ", full grid " << worst_reference
            << "\n";
  EXPECT_LT(worst, 0.03);
  EXPECT_LT(worst, worst_reference + 0.015);
  // Same cells, same provenance; colours within the gain difference.
  EXPECT_EQ(CountDifferent(actual.coverage, expected.coverage), 0);
  // The robust medoid and the consistency test compare colours, so slightly
  // different gains may pick another of the kept views where several are
  // nearly equal (12 views, weights density^vote_density_power): the colours stay close.
  const int moved = CountDifferent(actual.provenance, expected.provenance);
  if (GetParam() == FusionPolicy::kRobust || GetParam() == FusionPolicy::kFused) {
    EXPECT_LT(moved, 0.15 * cv::countNonZero(expected.coverage));
  } else {
    EXPECT_EQ(moved, 0);
  }
  cv::Mat diff;
  cv::absdiff(actual.label, expected.label, diff);
  std::cout << "provenance moved in " << moved << " cells, mean colour difference "
            << cv::mean(diff, expected.coverage)[0] << "\n";
  EXPECT_LT(cv::mean(diff, expected.coverage)[0], 1.5);
}

INSTANTIATE_TEST_SUITE_P(Policies, BuildLabelPolicies,
                         ::testing::Values(FusionPolicy::kLatest, FusionPolicy::kBest,
                                           FusionPolicy::kRobust, FusionPolicy::kFused),
                         [](const auto& info) { return FusionPolicyName(info.param); });

TEST(BuildLabel, RejectsCandidatesOutOfOrder) {
  const Drive& d = TestDrive();
  const BevMapper mapper = MakeMapper(d);
  auto candidates = Candidates(d);
  std::swap(candidates[2], candidates[3]);
  EXPECT_THROW(BuildLabel(mapper, candidates, StitchOptions()), Error);
}

TEST(GainLatticeStride, KeepsAboutTwoThousandCells) {
  EXPECT_EQ(GainLatticeStride(512, 256), 8);
  EXPECT_EQ(GainLatticeStride(128, 64), 2);
  EXPECT_EQ(GainLatticeStride(1, 1), 1);
  EXPECT_LE(GainLatticeStride(100000, 100000), 16);
}

}  // namespace
}  // namespace bipm
