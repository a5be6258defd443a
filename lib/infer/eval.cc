#include "infer/eval.h"

#include <tbb/parallel_pipeline.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/files.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "infer/eval_metrics.h"
#include "infer/eval_results.h"
#include "infer/eval_shards.h"
#include "infer/generator.h"

namespace bipm {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// A pair flowing through the pipeline: its images until they are written,
// and the record it leaves for the result files.
struct Item : EvalRecord {
  int index = 0;  // position in the sorted ids
  bool skip = false;
  std::string error;
  EvalImages images;
};

cv::Mat ReadImage(const fs::path& path, int flags, int rows, int cols) {
  cv::Mat m = cv::imread(path.string(), flags);
  if (m.empty()) throw InputError(path.string(), "cannot read image");
  if (m.rows != rows || m.cols != cols) {
    throw InputError(path.string(),
                     Concat("size ", m.cols, "x", m.rows, ", expected ", cols, "x", rows));
  }
  return m;
}

}  // namespace

void EvalOptions::Validate() const {
  BIPM_CHECK(!model.empty(), "eval: --model is required");
  BIPM_CHECK(!dataset.empty(), "eval: --dataset is required");
  BIPM_CHECK(!out.empty(), "eval: --out is required");
  BIPM_CHECK(!split.empty() && split.find('/') == std::string::npos, "eval: bad --split '", split,
             "'");
  BIPM_CHECK(max_pairs >= 0, "eval: --max-pairs must be >= 0");
  BIPM_CHECK(bands >= 1 && bands <= 64, "eval: --bands must be in 1..64");
  BIPM_CHECK(paint_threshold >= 0 && paint_threshold <= 255, "eval: --paint-threshold 0..255");
  BIPM_CHECK(paint_contrast >= 0 && paint_contrast <= 255, "eval: --paint-contrast 0..255");
  BIPM_CHECK(report_images >= 0 && report_images <= 1000, "eval: --report-images 0..1000");
  BIPM_CHECK(pipeline_tokens >= 1 && pipeline_tokens <= 64, "eval: --tokens 1..64");
  shard.Validate("eval");
}

EvalSummary RunEval(const EvalOptions& options) {
  options.Validate();
  // OpenCV DNN has its own thread pool; hold it to the same --threads limit.
  cv::setNumThreads(GetThreadCount());
  const GeneratorDatasetSpec spec = ReadGeneratorDatasetSpec(options.dataset / "dataset.yaml");
  BevGenerator generator = BevGenerator::Load(options.model);
  generator.ValidateAgainst(spec);
  const fs::path split_a = options.dataset / (options.split + "_A");
  if (!fs::is_directory(split_a)) throw Error(Concat(split_a.string(), ": no such directory"));
  std::vector<std::string> ids;
  for (const auto& entry : fs::directory_iterator(split_a)) {
    if (entry.path().extension() == ".png") ids.push_back(entry.path().stem().string());
  }
  std::sort(ids.begin(), ids.end());
  if (options.max_pairs > 0 && static_cast<int>(ids.size()) > options.max_pairs) {
    ids.resize(options.max_pairs);
  }
  BIPM_CHECK(!ids.empty(), split_a.string(), ": no PNG images");
  // Not a structured binding: lambdas below use them (clang 14, C++17).
  const std::pair<size_t, size_t> block = options.shard.Range(ids.size());
  const size_t block_begin = block.first, block_end = block.second;
  const fs::path gt_dir = options.dataset / (options.split + "_gt");
  const fs::path gtmark_dir = options.dataset / (options.split + "_gtmark");
  const bool has_gt = fs::is_directory(gt_dir);
  const bool has_gtmark = has_gt && fs::is_directory(gtmark_dir);
  CreateDirectories(options.out / "pairs");
  CreateDirectories(options.out / "generated");
  MetricSettings settings;
  settings.bands = MakeEvalBands(spec.bev_rows, options.bands);
  settings.paint_threshold = options.paint_threshold;
  settings.paint_contrast = options.paint_contrast;
  settings.has_gt = has_gt;
  settings.has_gtmark = has_gtmark;
  auto sub = [&](const std::string& what, const std::string& id) {
    return options.dataset / (options.split + "_" + what) / (id + ".png");
  };

  std::vector<std::shared_ptr<EvalRecord>> done;
  // Items are owned here and passed through the pipeline as raw pointers: a
  // pipeline cancelled by an exception (a failed write, say) does not destroy
  // the tokens in flight, so shared_ptr tokens would leak their items.
  std::vector<std::shared_ptr<Item>> owned;
  double network_seconds = 0;
  int skipped = 0;
  size_t next = block_begin;
  ProgressBar progress("eval", static_cast<int64_t>(block_end - block_begin));
  const Clock::time_point start = Clock::now();
  tbb::parallel_pipeline(
      static_cast<size_t>(options.pipeline_tokens),
      tbb::make_filter<
          void, Item*>(tbb::filter_mode::serial_in_order, [&](tbb::flow_control& fc) -> Item* {
        if (next >= block_end) {
          fc.stop();
          return nullptr;
        }
        owned.push_back(std::make_shared<Item>());
        Item* item = owned.back().get();
        item->index = static_cast<int>(next);
        item->id = ids[next++];
        try {
          const std::string& id = item->id;
          item->images.front =
              ReadImage(sub("A", id), cv::IMREAD_COLOR, spec.front_height, spec.front_width);
          item->images.ipm =
              ReadImage(sub("ipm", id), cv::IMREAD_COLOR, spec.bev_rows, spec.bev_cols);
          item->images.label =
              ReadImage(sub("B", id), cv::IMREAD_COLOR, spec.bev_rows, spec.bev_cols);
          item->images.mask =
              ReadImage(sub("mask", id), cv::IMREAD_GRAYSCALE, spec.bev_rows, spec.bev_cols) >= 128;
          if (has_gt) {
            item->images.gt =
                ReadImage(sub("gt", id), cv::IMREAD_COLOR, spec.bev_rows, spec.bev_cols);
          }
          if (has_gtmark) {
            item->images.gtmark = ReadImage(sub("gtmark", id), cv::IMREAD_GRAYSCALE, spec.bev_rows,
                                            spec.bev_cols) >= 128;
          }
        } catch (const Error& e) {
          item->skip = true;
          item->error = e.what();
        }
        return item;
      }) & tbb::make_filter<Item*, Item*>(tbb::filter_mode::serial_in_order, [&](Item* item) {
        if (item->skip) return item;
        const Clock::time_point t0 = Clock::now();
        item->images.generated = generator.Run(item->images.front);
        network_seconds += Seconds(t0, Clock::now());
        return item;
      }) & tbb::make_filter<Item*, Item*>(tbb::filter_mode::parallel, [&](Item* item) {
        if (item->skip) return item;
        MeasurePair(item->images, settings, item);
        // Paired image: front (scaled to the BEV height) | IPM | generated | label [| GT].
        cv::Mat front_scaled;
        const int fw = std::max(
            1, static_cast<int>(std::lround(item->images.front.cols * double(spec.bev_rows) /
                                            item->images.front.rows)));
        cv::resize(item->images.front, front_scaled, cv::Size(fw, spec.bev_rows), 0, 0,
                   cv::INTER_AREA);
        std::vector<cv::Mat> parts = {front_scaled, item->images.ipm, item->images.generated,
                                      item->images.label};
        if (has_gt) parts.push_back(item->images.gt);
        std::vector<cv::Mat> spaced;
        const cv::Mat gap(spec.bev_rows, 2, CV_8UC3, cv::Scalar(255, 255, 255));
        for (size_t i = 0; i < parts.size(); ++i) {
          if (i) spaced.push_back(gap);
          spaced.push_back(parts[i]);
        }
        cv::Mat paired;
        cv::hconcat(spaced, paired);
        cv::imencode(".png", paired, item->paired_png);
        return item;
      }) & tbb::make_filter<Item*, void>(tbb::filter_mode::serial_in_order, [&](Item* item) {
        progress.Advance();
        if (item->skip) {
          LogWarning("eval: skipping pair ", item->id, ": ", item->error);
          ++skipped;
          return;
        }
        std::vector<uint8_t> generated_png;
        cv::imencode(".png", item->images.generated, generated_png);
        WriteFileAtomic(options.out / "generated" / (item->id + ".png"), generated_png.data(),
                        generated_png.size());
        WriteFileAtomic(options.out / "pairs" / (item->id + ".png"), item->paired_png.data(),
                        item->paired_png.size());
        item->images = EvalImages();  // keep only what the report needs
        if (static_cast<int>(done.size()) >= options.report_images || options.shard.enabled()) {
          item->paired_png.clear();
        }
        done.push_back(owned[static_cast<size_t>(item->index) - block_begin]);
      }));
  progress.Finish();
  const double wall = Seconds(start, Clock::now());
  if (options.shard.enabled()) {
    WriteEvalShardRecord(options, ids, done, skipped, wall, network_seconds);
    EvalSummary summary;
    summary.pairs = static_cast<int>(done.size());
    summary.has_gt = has_gt;
    summary.wall_seconds = wall;
    summary.network_seconds = network_seconds;
    return summary;
  }
  BIPM_CHECK(!done.empty(), "eval: every pair of ", split_a.string(), " failed");
  EvalRunFacts facts;
  facts.skipped = skipped;
  facts.has_gt = has_gt;
  facts.has_gtmark = has_gtmark;
  facts.wall_seconds = wall;
  facts.network_seconds = network_seconds;
  return WriteEvalResults(options, spec, done, facts);
}

}  // namespace bipm
