// The runner of `bipm eval`: reads the pairs of one split, runs the
// generator and measures every pair in a TBB pipeline, then writes the
// result files (eval_results.h) or, with --shard, a shard record
// (eval_shards.h).
#include "pipeline/eval.h"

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
#include "infer/generator.h"
#include "pipeline/eval_results.h"
#include "pipeline/eval_shards.h"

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

// The stems of the split's *_A images, sorted, at most max_pairs of them.
std::vector<std::string> ListPairIds(const EvalOptions& options, const fs::path& split_a) {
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
  return ids;
}

// The paired image, PNG: front (scaled to the BEV height) | IPM | generated
// | label [| GT], 2-pixel white gaps between.
std::vector<uint8_t> PairedPng(const EvalImages& images, int bev_rows, bool has_gt) {
  cv::Mat front_scaled;
  const int fw = std::max(
      1, static_cast<int>(std::lround(images.front.cols * double(bev_rows) / images.front.rows)));
  cv::resize(images.front, front_scaled, cv::Size(fw, bev_rows), 0, 0, cv::INTER_AREA);
  std::vector<cv::Mat> parts = {front_scaled, images.ipm, images.generated, images.label};
  if (has_gt) parts.push_back(images.gt);
  std::vector<cv::Mat> spaced;
  const cv::Mat gap(bev_rows, 2, CV_8UC3, cv::Scalar(255, 255, 255));
  for (size_t i = 0; i < parts.size(); ++i) {
    if (i) spaced.push_back(gap);
    spaced.push_back(parts[i]);
  }
  cv::Mat paired;
  cv::hconcat(spaced, paired);
  std::vector<uint8_t> png;
  cv::imencode(".png", paired, png);
  return png;
}

// One block of pairs through a TBB pipeline: read (serial, in order), the
// generator (serial: one network, and it sums network_seconds), the metrics
// (parallel), write (serial, in order). Holds what the stages share.
class EvalPipeline {
 public:
  EvalPipeline(const EvalOptions& options, const GeneratorDatasetSpec& spec,
               BevGenerator& generator, const std::vector<std::string>& ids, bool has_gt,
               bool has_gtmark)
      : options_(options), spec_(spec), generator_(generator), ids_(ids) {
    const std::pair<size_t, size_t> block = options.shard.Range(ids.size());
    block_begin_ = block.first;
    block_end_ = block.second;
    next_ = block_begin_;
    settings_.bands = MakeEvalBands(spec.bev_rows, options.bands);
    settings_.paint_threshold = options.paint_threshold;
    settings_.paint_contrast = options.paint_contrast;
    settings_.has_gt = has_gt;
    settings_.has_gtmark = has_gtmark;
  }

  // Runs the block and returns its wall time; afterwards done() holds the
  // evaluated pairs in order.
  double Run() {
    ProgressBar progress("eval", static_cast<int64_t>(block_end_ - block_begin_));
    progress_ = &progress;
    const Clock::time_point start = Clock::now();
    tbb::parallel_pipeline(
        static_cast<size_t>(options_.pipeline_tokens),
        tbb::make_filter<void, Item*>(tbb::filter_mode::serial_in_order,
                                      [this](tbb::flow_control& fc) { return Read(fc); }) &
            tbb::make_filter<Item*, Item*>(tbb::filter_mode::serial_in_order,
                                           [this](Item* item) { return Generate(item); }) &
            tbb::make_filter<Item*, Item*>(tbb::filter_mode::parallel,
                                           [this](Item* item) { return Measure(item); }) &
            tbb::make_filter<Item*, void>(tbb::filter_mode::serial_in_order,
                                          [this](Item* item) { Write(item); }));
    progress.Finish();
    progress_ = nullptr;
    return Seconds(start, Clock::now());
  }

  const std::vector<std::shared_ptr<EvalRecord>>& done() const { return done_; }
  int skipped() const { return skipped_; }
  double network_seconds() const { return network_seconds_; }

 private:
  fs::path PairImage(const std::string& what, const std::string& id) const {
    return options_.dataset / (options_.split + "_" + what) / (id + ".png");
  }

  // The next pair of the block with its images; a pair that cannot be read
  // is marked skip (and reported by Write).
  Item* Read(tbb::flow_control& fc) {
    if (next_ >= block_end_) {
      fc.stop();
      return nullptr;
    }
    owned_.push_back(std::make_shared<Item>());
    Item* item = owned_.back().get();
    item->index = static_cast<int>(next_);
    item->id = ids_[next_++];
    try {
      ReadImages(item->id, &item->images);
    } catch (const Error& e) {
      item->skip = true;
      item->error = e.what();
    }
    return item;
  }

  void ReadImages(const std::string& id, EvalImages* images) const {
    const int rows = spec_.bev_rows, cols = spec_.bev_cols;
    images->front =
        ReadImage(PairImage("A", id), cv::IMREAD_COLOR, spec_.front_height, spec_.front_width);
    images->ipm = ReadImage(PairImage("ipm", id), cv::IMREAD_COLOR, rows, cols);
    images->label = ReadImage(PairImage("B", id), cv::IMREAD_COLOR, rows, cols);
    images->mask = ReadImage(PairImage("mask", id), cv::IMREAD_GRAYSCALE, rows, cols) >= 128;
    if (settings_.has_gt) {
      images->gt = ReadImage(PairImage("gt", id), cv::IMREAD_COLOR, rows, cols);
    }
    if (settings_.has_gtmark) {
      images->gtmark = ReadImage(PairImage("gtmark", id), cv::IMREAD_GRAYSCALE, rows, cols) >= 128;
    }
  }

  Item* Generate(Item* item) {
    if (item->skip) return item;
    const Clock::time_point t0 = Clock::now();
    item->images.generated = generator_.Run(item->images.front);
    network_seconds_ += Seconds(t0, Clock::now());
    return item;
  }

  Item* Measure(Item* item) const {
    if (item->skip) return item;
    MeasurePair(item->images, settings_, item);
    item->paired_png = PairedPng(item->images, spec_.bev_rows, settings_.has_gt);
    return item;
  }

  // Writes the pair's images and keeps its record (and, for the first
  // report_images pairs of an unsharded run, its paired image).
  void Write(Item* item) {
    progress_->Advance();
    if (item->skip) {
      LogWarning("eval: skipping pair ", item->id, ": ", item->error);
      ++skipped_;
      return;
    }
    std::vector<uint8_t> generated_png;
    cv::imencode(".png", item->images.generated, generated_png);
    WriteFileAtomic(options_.out / "generated" / (item->id + ".png"), generated_png.data(),
                    generated_png.size());
    WriteFileAtomic(options_.out / "pairs" / (item->id + ".png"), item->paired_png.data(),
                    item->paired_png.size());
    item->images = EvalImages();  // keep only what the report needs
    if (static_cast<int>(done_.size()) >= options_.report_images || options_.shard.enabled()) {
      item->paired_png.clear();
    }
    done_.push_back(owned_[static_cast<size_t>(item->index) - block_begin_]);
  }

  const EvalOptions& options_;
  const GeneratorDatasetSpec& spec_;
  BevGenerator& generator_;
  const std::vector<std::string>& ids_;
  MetricSettings settings_;
  size_t block_begin_ = 0, block_end_ = 0, next_ = 0;
  ProgressBar* progress_ = nullptr;
  // Items are owned here and passed through the pipeline as raw pointers: a
  // pipeline cancelled by an exception (a failed write, say) does not destroy
  // the tokens in flight, so shared_ptr tokens would leak their items.
  std::vector<std::shared_ptr<Item>> owned_;
  std::vector<std::shared_ptr<EvalRecord>> done_;
  double network_seconds_ = 0;
  int skipped_ = 0;
};

}  // namespace

void EvalOptions::Validate() const {
  ValidateFields(*this, "eval");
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
  const std::vector<std::string> ids = ListPairIds(options, split_a);
  EvalRunFacts facts;
  facts.has_gt = fs::is_directory(options.dataset / (options.split + "_gt"));
  facts.has_gtmark =
      facts.has_gt && fs::is_directory(options.dataset / (options.split + "_gtmark"));
  CreateDirectories(options.out / "pairs");
  CreateDirectories(options.out / "generated");

  EvalPipeline pipeline(options, spec, generator, ids, facts.has_gt, facts.has_gtmark);
  facts.wall_seconds = pipeline.Run();
  facts.network_seconds = pipeline.network_seconds();
  facts.skipped = pipeline.skipped();
  const std::vector<std::shared_ptr<EvalRecord>>& done = pipeline.done();
  if (options.shard.enabled()) {
    WriteEvalShardRecord(options, ids, done, facts.skipped, facts.wall_seconds,
                         facts.network_seconds);
    EvalSummary summary;
    summary.pairs = static_cast<int>(done.size());
    summary.has_gt = facts.has_gt;
    summary.wall_seconds = facts.wall_seconds;
    summary.network_seconds = facts.network_seconds;
    return summary;
  }
  BIPM_CHECK(!done.empty(), "eval: every pair of ", split_a.string(), " failed");
  return WriteEvalResults(options, spec, done, facts);
}

}  // namespace bipm
