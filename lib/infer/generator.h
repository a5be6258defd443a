// Runs the exported IST generator (scripts/ist_gan/export_onnx.py) with
// OpenCV DNN and the project's custom layers.
#pragma once

#include <array>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#include <string>

namespace bipm {

// What the generator needs from DATASET/dataset.yaml (docs/generator.md).
struct GeneratorDatasetSpec {
  int front_width = 0;  // size of the *_A images
  int front_height = 0;
  int bev_rows = 0;  // size of the *_B / *_ipm / *_mask images
  int bev_cols = 0;
  std::array<double, 9> bev_from_front{};  // front pixel -> BEV pixel, row-major
  // BEV grid (metres); the evaluation's distance bands use x_min/x_max.
  double x_min = 0, x_max = 0, y_min = 0, y_max = 0, resolution = 0;
};

// Reads and validates dataset.yaml; throws InputError naming the file.
GeneratorDatasetSpec ReadGeneratorDatasetSpec(const std::filesystem::path& dataset_yaml);

// The sidecar MODEL.onnx.yaml written by export_onnx.py.
struct GeneratorModelSpec {
  int input_width = 0, input_height = 0;
  int output_cols = 0, output_rows = 0;
  std::array<double, 9> bev_from_front{};
};

// How far apart two bev_from_front homographies put the BEV grid: its four
// corners and centre, mapped into the front image by one and back by the
// other (both ways), in BEV pixels; infinity when either is singular or maps
// a point to infinity.
double HomographyReprojectionError(const std::array<double, 9>& a, const std::array<double, 9>& b,
                                   int bev_cols, int bev_rows);
// ValidateAgainst refuses a model whose homography is farther than this.
constexpr double kMaxHomographyErrorPx = 0.5;

class BevGenerator {
 public:
  // Loads MODEL.onnx and MODEL.onnx.yaml, registers the custom layers, and
  // runs one dummy image to check the network's output shape. Throws Error.
  static BevGenerator Load(const std::filesystem::path& onnx_path);

  // Throws Error when the model was exported for other image sizes or a
  // bev_from_front that puts the BEV grid more than kMaxHomographyErrorPx
  // away from the dataset's (HomographyReprojectionError).
  void ValidateAgainst(const GeneratorDatasetSpec& dataset) const;

  // front_bgr: CV_8UC3 of the model's input size. Returns the CV_8UC3 BEV.
  // Not thread safe (one cv::dnn::Net); use one BevGenerator per thread.
  cv::Mat Run(const cv::Mat& front_bgr);

  // Raw network call: float NCHW blob in [-1, 1] -> float NCHW output.
  cv::Mat RunBlob(const cv::Mat& blob);

  const GeneratorModelSpec& spec() const { return spec_; }

 private:
  BevGenerator() = default;
  cv::dnn::Net net_;
  GeneratorModelSpec spec_;
  std::string path_;
};

}  // namespace bipm
