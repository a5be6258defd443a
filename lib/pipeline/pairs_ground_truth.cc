#include "pipeline/pairs_ground_truth.h"

#include "synth/ground_truth.h"

namespace bipm {
namespace {

class SynthGroundTruthSource : public GroundTruthSource {
 public:
  explicit SynthGroundTruthSource(SynthGroundTruth gt) : gt_(std::move(gt)) {}
  void Render(int64_t timestamp, const Calibration& calib, int supersample, cv::Mat* bev,
              cv::Mat* marks) const override {
    const size_t frame = gt_.FrameOf(timestamp);
    *bev = RenderGroundTruthBev(gt_, frame, gt_.road_plane, calib.grid, supersample);
    *marks = RenderGroundTruthMarkingBev(gt_, frame, gt_.road_plane, calib.grid, supersample);
  }
  void RenderFreeShare(int64_t label_timestamp, const std::vector<int64_t>& view_timestamps,
                       const Calibration& calib, cv::Mat* share, cv::Mat* views) const override {
    std::vector<size_t> frames;
    frames.reserve(view_timestamps.size());
    for (const int64_t t : view_timestamps) frames.push_back(gt_.FrameOf(t));
    RenderGroundTruthFreeShare(gt_, gt_.FrameOf(label_timestamp), frames, gt_.road_plane,
                               calib.grid, share, views);
  }

 private:
  SynthGroundTruth gt_;
};

}  // namespace

std::unique_ptr<GroundTruthSource> OpenGroundTruth(const std::filesystem::path& traversal_root) {
  std::error_code ec;
  if (!std::filesystem::is_directory(traversal_root / "gt", ec) ||
      !std::filesystem::is_regular_file(traversal_root / "synth.yaml", ec)) {
    return nullptr;
  }
  return std::make_unique<SynthGroundTruthSource>(LoadSynthGroundTruth(traversal_root));
}

}  // namespace bipm
