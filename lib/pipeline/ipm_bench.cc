#include "pipeline/ipm_bench.h"

#include <chrono>
#include <opencv2/imgproc.hpp>

#include "bev/sampler.h"
#include "core/error.h"
#include "core/parallel.h"
#include "robotcar/image.h"

namespace bipm {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace

void BenchIpm(const IpmBenchSetup& setup, IpmSummary* summary) {
  const int levels = setup.sampling.anti_alias ? setup.map.levels_needed : 1;
  // Sequential, one thread per stage, so the figures are per-frame costs.
  BevMapOptions point_options = setup.sampling;
  point_options.anti_alias = false;
  const BevSamplingMap point_map =
      setup.rig.Mapper(setup.calib, setup.calib.grid, point_options)->Map();
  cv::Matx33d hm;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) hm(i, j) = summary->image_from_bev(i, j);
  double decode = 0, ipm = 0, point = 0, two_step = 0;
  int timed = 0;
  const int threads_before = GetThreadCount();
  SetThreadCount(1);
  {
    // A pair map as label stitching asks for it: frame j 3 m ahead, turned.
    BevSamplingMap pair_map;
    const Pose j_from_i = PoseFromXyzRpy(-3.0, 0.2, 0.0, 0.0, 0.0, 0.02);
    const Clock::time_point t0 = Clock::now();
    for (int k = 0; k < 20; ++k) setup.mapper.MapPair(j_from_i, &pair_map);
    summary->map_pair_ms = 1e3 * SecondsSince(t0) / 20;
  }
  for (size_t f = setup.begin; f < setup.end; ++f) {
    const int64_t ts = setup.frames[f];
    cv::Mat raw;
    Clock::time_point t0 = Clock::now();
    try {
      raw = LoadBayerImage(setup.traversal.ImagePath(setup.stream, ts), setup.rig.bayer,
                           setup.calib.demosaic, setup.calib.image_width, setup.calib.image_height);
    } catch (const Error& e) {
      summary->failures.push_back(e.what());
      continue;
    }
    decode += SecondsSince(t0);
    cv::Mat bev;
    t0 = Clock::now();
    SampleBev(RawPyramid(raw, levels), setup.map, &bev);
    ipm += SecondsSince(t0);
    t0 = Clock::now();
    SampleBev(RawPyramid(raw, 1), point_map, &bev);
    point += SecondsSince(t0);
    t0 = Clock::now();
    cv::warpPerspective(setup.rig.camera->Undistort(raw), bev, hm,
                        cv::Size(setup.map.cols, setup.map.rows),
                        cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
    two_step += SecondsSince(t0);
    ++timed;
  }
  SetThreadCount(threads_before);
  if (timed > 0) {
    summary->decode_ms = 1e3 * decode / timed;
    summary->ipm_ms = 1e3 * ipm / timed;
    summary->point_ipm_ms = 1e3 * point / timed;
    summary->undistort_warp_ms = 1e3 * two_step / timed;
  }
  summary->frames_written = 0;
}

}  // namespace bipm
