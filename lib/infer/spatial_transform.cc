#include "infer/spatial_transform.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <mutex>
#include <opencv2/dnn.hpp>
#include <opencv2/dnn/layer.details.hpp>
#include <opencv2/dnn/shape_utils.hpp>

#include "core/error.h"

namespace bipm {
namespace {

constexpr float kMinDepth = 1e-6f;

// Bilinear sample at pixel coordinates (ix, iy), zero outside: the corner
// weights and bounds tests of torch's grid_sampler_2d (zeros padding).
inline float SampleBilinear(const float* plane, int h, int w, float ix, float iy) {
  const float x0f = std::floor(ix);
  const float y0f = std::floor(iy);
  const int x0 = static_cast<int>(x0f);
  const int y0 = static_cast<int>(y0f);
  const float east = ix - x0f, west = 1.0f - east;
  const float south = iy - y0f, north = 1.0f - south;
  float value = 0.0f;
  const bool x0_in = x0 >= 0 && x0 < w, x1_in = x0 + 1 >= 0 && x0 + 1 < w;
  if (y0 >= 0 && y0 < h) {
    const float* row = plane + static_cast<size_t>(y0) * w;
    if (x0_in) value += row[x0] * west * north;
    if (x1_in) value += row[x0 + 1] * east * north;
  }
  if (y0 + 1 >= 0 && y0 + 1 < h) {
    const float* row = plane + static_cast<size_t>(y0 + 1) * w;
    if (x0_in) value += row[x0] * west * south;
    if (x1_in) value += row[x0 + 1] * east * south;
  }
  return value;
}

class SpatialTransformLayer : public cv::dnn::Layer {
 public:
  explicit SpatialTransformLayer(const cv::dnn::LayerParams& params) : cv::dnn::Layer(params) {
    BIPM_CHECK(params.has("ref") && params.has("out_h") && params.has("out_w"), "SpatialTransform ",
               params.name, ": needs attributes ref, out_h, out_w");
    const cv::dnn::DictValue& ref = params.get("ref");
    BIPM_CHECK(ref.size() == 9, "SpatialTransform ", params.name, ": ref has ", ref.size(),
               " values, expected 9");
    for (int i = 0; i < 9; ++i) ref_[i] = static_cast<float>(ref.get<double>(i));
    out_h_ = params.get<int>("out_h");
    out_w_ = params.get<int>("out_w");
    BIPM_CHECK(out_h_ > 0 && out_w_ > 0 && out_h_ <= 16384 && out_w_ <= 16384, "SpatialTransform ",
               params.name, ": bad output size ", out_h_, "x", out_w_);
  }

  static cv::Ptr<cv::dnn::Layer> create(cv::dnn::LayerParams& params) {
    return cv::makePtr<SpatialTransformLayer>(params);
  }

  bool getMemoryShapes(const std::vector<cv::dnn::MatShape>& inputs, int /*required_outputs*/,
                       std::vector<cv::dnn::MatShape>& outputs,
                       std::vector<cv::dnn::MatShape>& /*internals*/) const override {
    BIPM_CHECK(inputs.size() == 2, "SpatialTransform ", name, ": expects 2 inputs, got ",
               inputs.size());
    BIPM_CHECK(inputs[0].size() == 4, "SpatialTransform ", name, ": x must be 4-D");
    BIPM_CHECK(cv::dnn::total(inputs[1]) == inputs[0][0] * 9, "SpatialTransform ", name,
               ": pert must hold 9 values per batch item");
    outputs.assign(1, cv::dnn::MatShape{inputs[0][0], inputs[0][1], out_h_, out_w_});
    return false;
  }

  void forward(cv::InputArrayOfArrays inputs_arr, cv::OutputArrayOfArrays outputs_arr,
               cv::OutputArrayOfArrays /*internals*/) override {
    std::vector<cv::Mat> inputs, outputs;
    inputs_arr.getMatVector(inputs);
    outputs_arr.getMatVector(outputs);
    const cv::Mat& x = inputs[0];
    const cv::Mat pert = inputs[1].isContinuous() ? inputs[1] : inputs[1].clone();
    BIPM_CHECK(x.type() == CV_32F && pert.type() == CV_32F && x.dims == 4 && x.isContinuous(),
               "SpatialTransform ", name, ": expects float 4-D input");
    cv::Mat& out = outputs[0];
    SpatialTransformForward(x.ptr<float>(), x.size[0], x.size[1], x.size[2], x.size[3],
                            pert.ptr<float>(), ref_, out_h_, out_w_, out.ptr<float>());
  }

 private:
  std::array<float, 9> ref_{};
  int out_h_ = 0;
  int out_w_ = 0;
};

}  // namespace

void SpatialTransformForward(const float* x, int n, int c, int h, int w, const float* pert,
                             const std::array<float, 9>& ref, int out_h, int out_w, float* out) {
  const size_t in_plane = static_cast<size_t>(h) * w;
  const size_t out_plane = static_cast<size_t>(out_h) * out_w;
  for (int b = 0; b < n; ++b) {
    // M = ref * pert, as torch.matmul in float.
    std::array<float, 9> m{};
    const float* p = pert + static_cast<size_t>(b) * 9;
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) {
        m[r * 3 + k] = ref[r * 3 + 0] * p[0 * 3 + k] + ref[r * 3 + 1] * p[1 * 3 + k] +
                       ref[r * 3 + 2] * p[2 * 3 + k];
      }
    }
    const float* xb = x + static_cast<size_t>(b) * c * in_plane;
    float* ob = out + static_cast<size_t>(b) * c * out_plane;
    tbb::parallel_for(tbb::blocked_range<int>(0, out_h), [&](const tbb::blocked_range<int>& rows) {
      for (int i = rows.begin(); i != rows.end(); ++i) {
        const float yo = (2.0f * static_cast<float>(i) + 1.0f) / static_cast<float>(out_h) - 1.0f;
        for (int j = 0; j < out_w; ++j) {
          const float xo = (2.0f * static_cast<float>(j) + 1.0f) / static_cast<float>(out_w) - 1.0f;
          const float px = m[0] * xo + m[1] * yo + m[2];
          const float py = m[3] * xo + m[4] * yo + m[5];
          const float pw = m[6] * xo + m[7] * yo + m[8];
          const size_t o = static_cast<size_t>(i) * out_w + j;
          bool inside = pw > kMinDepth;
          float ix = 0.0f, iy = 0.0f;
          if (inside) {
            // grid_sample unnormalisation, align_corners = false.
            ix = ((px / pw + 1.0f) * static_cast<float>(w) - 1.0f) / 2.0f;
            iy = ((py / pw + 1.0f) * static_cast<float>(h) - 1.0f) / 2.0f;
            // Beyond one pixel outside every corner is padding (and the int
            // conversion below must not overflow).
            inside = ix > -1.0f && ix < static_cast<float>(w) && iy > -1.0f &&
                     iy < static_cast<float>(h);
          }
          for (int ch = 0; ch < c; ++ch) {
            ob[ch * out_plane + o] =
                inside ? SampleBilinear(xb + ch * in_plane, h, w, ix, iy) : 0.0f;
          }
        }
      }
    });
  }
}

void RegisterDnnLayers() {
  static std::once_flag once;
  std::call_once(once, [] {
    cv::dnn::LayerFactory::registerLayer("bipm.SpatialTransform", SpatialTransformLayer::create);
    cv::dnn::LayerFactory::registerLayer("SpatialTransform", SpatialTransformLayer::create);
  });
}

}  // namespace bipm
