#include "pipeline/demosaic_frames.h"

#include <chrono>
#include <cstdio>
#include <opencv2/core.hpp>

#include "bev/calibration.h"
#include "core/error.h"
#include "core/files.h"
#include "core/parallel.h"
#include "robotcar/traversal.h"

namespace bipm {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return 1e3 * std::chrono::duration<double>(Clock::now() - start).count();
}

// Restores OpenCV's and TBB's thread counts on every exit path.
class SingleThread {
 public:
  SingleThread() : tbb_(GetThreadCount()), opencv_(cv::getNumThreads()) {
    SetThreadCount(1);
    cv::setNumThreads(1);
  }
  ~SingleThread() {
    SetThreadCount(tbb_);
    cv::setNumThreads(opencv_);
  }
  SingleThread(const SingleThread&) = delete;
  SingleThread& operator=(const SingleThread&) = delete;

 private:
  int tbb_, opencv_;
};

}  // namespace

void DemosaicFramesOptions::Validate() const { ValidateFields(*this, "demosaic"); }

std::string DemosaicFramesSummary::ToString() const {
  char line[256];
  std::snprintf(line, sizeof(line),
                "demosaic %s (%s): %d frames of %dx%d; per frame (1 thread): decode %.2f ms, "
                "demosaic %.2f ms\n",
                DemosaicMethodName(method).c_str(), bayer.c_str(), frames, width, height, decode_ms,
                demosaic_ms);
  std::string text = line;
  for (const std::string& f : failures) text += "skipped: " + f + "\n";
  return text;
}

DemosaicFramesSummary DemosaicFrames(const DemosaicFramesOptions& options) {
  options.Validate();
  Calibration calib = LoadCalibration(options.calibration);
  for (const std::string& o : options.overrides) ApplyOverride(&calib, o);
  const Traversal traversal = OpenTraversal(options.traversal);
  const CameraStream& stream = traversal.RequireCamera(calib.camera_dir);
  const BayerPattern pattern =
      calib.bayer.empty() ? DefaultBayerPattern(calib.camera_dir) : ParseBayerPattern(calib.bayer);
  DemosaicFramesSummary summary;
  summary.method = options.method.empty() ? calib.demosaic : ParseDemosaicMethod(options.method);
  summary.bayer = BayerPatternName(pattern);
  summary.width = calib.image_width;
  summary.height = calib.image_height;
  if (!options.out.empty()) CreateDirectories(options.out);
  const SingleThread single_thread;
  double decode = 0, demosaic = 0;
  for (size_t i = 0; i < stream.timestamps.size(); i += static_cast<size_t>(options.every)) {
    const int64_t ts = stream.timestamps[i];
    cv::Mat mosaic;
    Clock::time_point start = Clock::now();
    try {
      mosaic =
          LoadBayerMosaic(traversal.ImagePath(stream, ts), calib.image_width, calib.image_height);
    } catch (const Error& e) {
      summary.failures.push_back(e.what());
      continue;
    }
    decode += MsSince(start);
    cv::Mat bgr;
    // OpenCV initialises its filters lazily (hundreds of ms once): not a per-frame cost.
    if (summary.frames == 0) bgr = DemosaicBayer(mosaic, pattern, summary.method);
    start = Clock::now();
    for (int k = 0; k < options.repeats; ++k) bgr = DemosaicBayer(mosaic, pattern, summary.method);
    demosaic += MsSince(start) / options.repeats;
    if (!options.out.empty()) WritePngAtomic(options.out / Concat(ts, ".png"), bgr);
    ++summary.frames;
  }
  if (summary.frames > 0) {
    summary.decode_ms = decode / summary.frames;
    summary.demosaic_ms = demosaic / summary.frames;
  }
  return summary;
}

}  // namespace bipm
