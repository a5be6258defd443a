#include "infer/eval_metrics.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace bipm {
namespace {

// ---------------------------------------------------------------------------
// Image metrics. Images are CV_8UC3, masks CV_8U (non-zero = inside).

double MeanL1(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  const int n = cv::countNonZero(mask);
  if (n == 0) return NAN;
  const cv::Scalar sum = cv::sum(diff.setTo(0, mask == 0));
  return (sum[0] + sum[1] + sum[2]) / (3.0 * n);
}

double Psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  const int n = cv::countNonZero(mask);
  if (n == 0) return NAN;
  cv::Mat fa, fb;
  a.convertTo(fa, CV_64F);
  b.convertTo(fb, CV_64F);
  cv::Mat d = fa - fb;
  d = d.mul(d);
  d.setTo(0, mask == 0);
  const cv::Scalar s = cv::sum(d);
  const double mse = (s[0] + s[1] + s[2]) / (3.0 * n);
  return mse <= 1e-10 ? 100.0 : 10.0 * std::log10(255.0 * 255.0 / mse);
}

// Psnr over the mask within each band of rows (NaN where a band has no
// masked pixel).
std::vector<double> PsnrByBand(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask,
                               const std::vector<EvalBand>& bands) {
  std::vector<double> out;
  for (const EvalBand& band : bands) {
    const cv::Range rows(band.row_begin, band.row_end);
    out.push_back(Psnr(a.rowRange(rows), b.rowRange(rows), mask.rowRange(rows)));
  }
  return out;
}

cv::Mat Grey(const cv::Mat& bgr) {
  cv::Mat g, f;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  g.convertTo(f, CV_64F);
  return f;
}

// SSIM of the grey images (11x11 Gaussian window, sigma 1.5, Wang et al.),
// averaged over the mask.
double Ssim(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  const int n = cv::countNonZero(mask);
  if (n == 0) return NAN;
  const cv::Mat x = Grey(a), y = Grey(b);
  const double c1 = std::pow(0.01 * 255, 2), c2 = std::pow(0.03 * 255, 2);
  auto blur = [](const cv::Mat& m) {
    cv::Mat o;
    cv::GaussianBlur(m, o, cv::Size(11, 11), 1.5, 1.5, cv::BORDER_REFLECT);
    return o;
  };
  const cv::Mat mx = blur(x), my = blur(y);
  const cv::Mat sxx = blur(x.mul(x)) - mx.mul(mx);
  const cv::Mat syy = blur(y.mul(y)) - my.mul(my);
  const cv::Mat sxy = blur(x.mul(y)) - mx.mul(my);
  cv::Mat num = (2 * mx.mul(my) + c1).mul(2 * sxy + c2);
  cv::Mat den = (mx.mul(mx) + my.mul(my) + c1).mul(sxx + syy + c2);
  cv::Mat map;
  cv::divide(num, den, map);
  return cv::mean(map, mask)[0];
}

// Mean squared Sobel gradient magnitude of the grey image over the mask.
std::vector<double> SharpnessByBand(const cv::Mat& bgr, const cv::Mat& mask,
                                    const std::vector<EvalBand>& bands) {
  const cv::Mat g = Grey(bgr);
  cv::Mat gx, gy;
  cv::Sobel(g, gx, CV_64F, 1, 0, 3, 1, 0, cv::BORDER_REPLICATE);
  cv::Sobel(g, gy, CV_64F, 0, 1, 3, 1, 0, cv::BORDER_REPLICATE);
  const cv::Mat energy = gx.mul(gx) + gy.mul(gy);
  std::vector<double> out;
  for (const EvalBand& b : bands) {
    const cv::Range rows(b.row_begin, b.row_end);
    const cv::Mat m = mask.rowRange(rows);
    out.push_back(cv::countNonZero(m) ? cv::mean(energy.rowRange(rows), m)[0] : NAN);
  }
  return out;
}

// The fixed bright-paint detector: grey >= threshold and >= contrast above
// the 31x31 local mean.
cv::Mat DetectPaint(const cv::Mat& bgr, int threshold, int contrast) {
  cv::Mat g, local;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  g.convertTo(g, CV_32F);
  cv::boxFilter(g, local, CV_32F, cv::Size(31, 31), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  cv::Mat bright = g >= threshold;
  cv::Mat contrasted = (g - local) >= contrast;
  return bright & contrasted;
}

// Coefficient of variation of the low-passed luminance over the road surface
// (the mask without detected paint): lower = more homogeneous illumination.
double IlluminationCv(const cv::Mat& bgr, const cv::Mat& mask, const cv::Mat& paint) {
  cv::Mat paint_wide;
  cv::dilate(paint, paint_wide, cv::Mat::ones(5, 5, CV_8U));
  const cv::Mat road = mask & (paint_wide == 0);
  if (cv::countNonZero(road) < 16) return NAN;
  cv::Mat low;
  const double sigma = std::max(2.0, bgr.cols / 16.0);
  cv::GaussianBlur(Grey(bgr), low, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  cv::Scalar mean, stddev;
  cv::meanStdDev(low, mean, stddev, road);
  return mean[0] > 1e-9 ? stddev[0] / mean[0] : NAN;
}

// ---------------------------------------------------------------------------
// One pair.

// "<kind>_vs_<reference>.l1", ".psnr" and ".ssim" over the label's mask.
void CompareWith(const char* kind, const cv::Mat& image, const char* reference_name,
                 const cv::Mat& reference, const cv::Mat& mask, std::map<std::string, double>* v) {
  const std::string key = Concat(kind, "_vs_", reference_name, ".");
  (*v)[key + "l1"] = MeanL1(image, reference, mask);
  (*v)[key + "psnr"] = Psnr(image, reference, mask);
  (*v)[key + "ssim"] = Ssim(image, reference, mask);
}

// The region sharpness, homogeneity and markings are measured on: the
// label's coverage where the IPM sees the road, shrunk by the Sobel/box
// support so the border is not an edge.
cv::Mat CommonRegion(const EvalImages& images) {
  cv::Mat ipm_valid;
  cv::cvtColor(images.ipm, ipm_valid, cv::COLOR_BGR2GRAY);
  cv::Mat region = images.mask & (ipm_valid > 0);
  cv::erode(region, region, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT,
            0);
  return region;
}

// Detected paint against the ground-truth markings inside the region.
MarkingCounts CountMarkings(const cv::Mat& region, const cv::Mat& paint, const cv::Mat& gtmark,
                            const EvalBand& band) {
  const cv::Range rows(band.row_begin, band.row_end);
  const cv::Mat r = region.rowRange(rows), p = paint.rowRange(rows), g = gtmark.rowRange(rows);
  MarkingCounts c;
  c.tp = cv::countNonZero(r & p & g);
  c.fp = cv::countNonZero(r & p & (g == 0));
  c.fn = cv::countNonZero(r & (p == 0) & g);
  return c;
}

// Sharpness by band, illumination homogeneity and (with GT markings) the
// marking counts of image kind k.
void MeasureKind(int k, const cv::Mat& image, const cv::Mat& region, const cv::Mat& gtmark,
                 const MetricSettings& settings, EvalRecord* record) {
  record->band_values[Concat(kEvalKinds[k], ".sharpness")] =
      SharpnessByBand(image, region, settings.bands);
  const cv::Mat paint = DetectPaint(image, settings.paint_threshold, settings.paint_contrast);
  record->values[Concat(kEvalKinds[k], ".illumination_cv")] = IlluminationCv(image, region, paint);
  if (!settings.has_gtmark) return;
  for (size_t b = 0; b < settings.bands.size(); ++b) {
    record->marks[k][b] = CountMarkings(region, paint, gtmark, settings.bands[b]);
  }
}

// ---------------------------------------------------------------------------
// Aggregation over the pairs.

double RateOrNan(int64_t hits, int64_t total) { return total ? double(hits) / total : NAN; }

// Means over the records of every per-pair value.
void MeanValues(const std::vector<std::shared_ptr<EvalRecord>>& records, EvalSummary* summary) {
  for (const auto& [key, value] : records.front()->values) {
    double sum = 0;
    int n = 0;
    for (const auto& record : records) {
      const double v = record->values.at(key);
      if (std::isfinite(v)) sum += v, ++n;
    }
    summary->aggregate[key] = n ? sum / n : NAN;
  }
}

// Means over the records of every per-band value, band by band.
void MeanBandValues(const std::vector<std::shared_ptr<EvalRecord>>& records, int nb,
                    EvalSummary* summary) {
  for (const auto& [key, values] : records.front()->band_values) {
    std::vector<double> mean(nb, 0.0);
    for (int b = 0; b < nb; ++b) {
      double sum = 0;
      int n = 0;
      for (const auto& record : records) {
        const double v = record->band_values.at(key)[b];
        if (std::isfinite(v)) sum += v, ++n;
      }
      mean[b] = n ? sum / n : NAN;
    }
    summary->per_band[key] = mean;
  }
}

// Marking recall and precision of each kind, per band and overall, from the
// counts pooled over the records (not a mean of per-pair rates).
void MarkingRates(const std::vector<std::shared_ptr<EvalRecord>>& records, int nb,
                  EvalSummary* summary) {
  for (int k = 0; k < kNumEvalKinds; ++k) {
    std::vector<double> recall(nb), precision(nb);
    MarkingCounts total;
    for (int b = 0; b < nb; ++b) {
      MarkingCounts c;
      for (const auto& record : records) {
        c.tp += record->marks[k][b].tp;
        c.fp += record->marks[k][b].fp;
        c.fn += record->marks[k][b].fn;
      }
      recall[b] = RateOrNan(c.tp, c.tp + c.fn);
      precision[b] = RateOrNan(c.tp, c.tp + c.fp);
      total.tp += c.tp, total.fp += c.fp, total.fn += c.fn;
    }
    summary->per_band[Concat(kEvalKinds[k], ".marking_recall")] = recall;
    summary->per_band[Concat(kEvalKinds[k], ".marking_precision")] = precision;
    summary->aggregate[Concat(kEvalKinds[k], ".marking_recall")] =
        RateOrNan(total.tp, total.tp + total.fn);
    summary->aggregate[Concat(kEvalKinds[k], ".marking_precision")] =
        RateOrNan(total.tp, total.tp + total.fp);
  }
}

}  // namespace

std::vector<EvalBand> MakeEvalBands(int rows, int count) {
  std::vector<EvalBand> bands;
  for (int b = 0; b < count; ++b) {
    // Band 0 is the bottom (nearest) group of rows.
    const int end = rows - (b * rows) / count;
    const int begin = rows - ((b + 1) * rows) / count;
    bands.push_back({begin, end});
  }
  return bands;
}

void MeasurePair(const EvalImages& images, const MetricSettings& settings, EvalRecord* record) {
  const cv::Mat* kinds[kNumEvalKinds] = {&images.ipm, &images.generated, &images.label};
  for (int k = 0; k < 2; ++k) {  // ipm and generated against the label
    CompareWith(kEvalKinds[k], *kinds[k], "label", images.label, images.mask, &record->values);
  }
  if (settings.has_gt) {
    for (int k = 0; k < kNumEvalKinds; ++k) {
      CompareWith(kEvalKinds[k], *kinds[k], "gt", images.gt, images.mask, &record->values);
      // "<kind>.psnr": against the ground truth, band by band, in the mask.
      record->band_values[Concat(kEvalKinds[k], ".psnr")] =
          PsnrByBand(*kinds[k], images.gt, images.mask, settings.bands);
    }
  }
  const cv::Mat region = CommonRegion(images);
  record->marks.assign(kNumEvalKinds, std::vector<MarkingCounts>(settings.bands.size()));
  for (int k = 0; k < kNumEvalKinds; ++k) {
    MeasureKind(k, *kinds[k], region, images.gtmark, settings, record);
  }
}

EvalSummary AggregateEvalRecords(const std::vector<std::shared_ptr<EvalRecord>>& records,
                                 const GeneratorDatasetSpec& spec, int bands, bool has_gt,
                                 bool has_gtmark) {
  EvalSummary summary;
  summary.pairs = static_cast<int>(records.size());
  summary.has_gt = has_gt;
  MeanValues(records, &summary);
  MeanBandValues(records, bands, &summary);
  if (has_gtmark) MarkingRates(records, bands, &summary);
  for (const EvalBand& b : MakeEvalBands(spec.bev_rows, bands)) {
    summary.band_near_m.push_back(spec.x_max - b.row_end * spec.resolution);
    summary.band_far_m.push_back(spec.x_max - b.row_begin * spec.resolution);
  }
  return summary;
}

}  // namespace bipm
