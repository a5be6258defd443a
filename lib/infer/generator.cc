#include "infer/generator.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <limits>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/log.h"
#include "infer/spatial_transform.h"

namespace bipm {
namespace {

template <typename T>
T Field(const YAML::Node& node, const std::string& key, const std::string& file) {
  const YAML::Node value = node[key];
  if (!value) throw InputError(file, value.Mark().line + 1, Concat("missing field '", key, "'"));
  try {
    return value.as<T>();
  } catch (const YAML::Exception&) {
    throw InputError(file, value.Mark().line + 1, Concat("bad value for '", key, "'"));
  }
}

YAML::Node LoadYaml(const std::filesystem::path& path) {
  try {
    return YAML::LoadFile(path.string());
  } catch (const YAML::BadFile&) {
    throw InputError(path.string(), "cannot open");
  } catch (const YAML::Exception& e) {
    throw InputError(path.string(), e.mark.line + 1, e.msg);
  }
}

std::array<double, 9> ReadMatrix(const YAML::Node& node, const std::string& key,
                                 const std::string& file) {
  const YAML::Node list = node[key];
  if (!list || !list.IsSequence() || list.size() != 9) {
    throw InputError(file, list ? list.Mark().line + 1 : 0,
                     Concat("'", key, "' must be a list of 9 numbers"));
  }
  std::array<double, 9> m{};
  for (size_t i = 0; i < 9; ++i) {
    try {
      m[i] = list[i].as<double>();
    } catch (const YAML::Exception&) {
      throw InputError(file, list[i].Mark().line + 1, Concat("'", key, "' entry is not a number"));
    }
    if (!std::isfinite(m[i])) throw InputError(file, list[i].Mark().line + 1, "non-finite value");
  }
  return m;
}

void CheckSize(int value, const std::string& what, const std::string& file) {
  if (value < 1 || value > 16384) {
    throw InputError(file, Concat(what, " = ", value, " out of range 1..16384"));
  }
}

}  // namespace

double HomographyReprojectionError(const std::array<double, 9>& a, const std::array<double, 9>& b,
                                   int bev_cols, int bev_rows) {
  const cv::Matx33d ha(a.data()), hb(b.data());
  if (!(std::abs(cv::determinant(ha)) > 0.0) || !(std::abs(cv::determinant(hb)) > 0.0)) {
    return std::numeric_limits<double>::infinity();
  }
  // Each direction: a BEV point taken into the front image by one
  // homography's inverse and back by the other. The entries differ in
  // scale by orders of magnitude, so only distances in pixels are fair.
  auto one_way = [&](const cv::Matx33d& from, const cv::Matx33d& to) {
    const cv::Matx33d round_trip = to * from.inv();
    const double w = bev_cols - 1.0, h = bev_rows - 1.0;
    const cv::Vec3d points[5] = {{0, 0, 1}, {w, 0, 1}, {0, h, 1}, {w, h, 1}, {w / 2, h / 2, 1}};
    double worst = 0.0;
    for (const cv::Vec3d& p : points) {
      const cv::Vec3d q = round_trip * p;
      if (!(std::abs(q[2]) > 1e-12)) return std::numeric_limits<double>::infinity();
      const double error = std::hypot(q[0] / q[2] - p[0], q[1] / q[2] - p[1]);
      if (!std::isfinite(error)) return std::numeric_limits<double>::infinity();
      worst = std::max(worst, error);
    }
    return worst;
  };
  return std::max(one_way(ha, hb), one_way(hb, ha));
}

GeneratorDatasetSpec ReadGeneratorDatasetSpec(const std::filesystem::path& dataset_yaml) {
  const std::string file = dataset_yaml.string();
  const YAML::Node doc = LoadYaml(dataset_yaml);
  if (!doc.IsMap()) throw InputError(file, "not a YAML mapping");
  GeneratorDatasetSpec spec;
  const YAML::Node front = doc["front_image"];
  const YAML::Node bev = doc["bev"];
  if (!front || !front.IsMap()) throw InputError(file, "missing mapping 'front_image'");
  if (!bev || !bev.IsMap()) throw InputError(file, "missing mapping 'bev'");
  spec.front_width = Field<int>(front, "width", file);
  spec.front_height = Field<int>(front, "height", file);
  spec.bev_rows = Field<int>(bev, "rows", file);
  spec.bev_cols = Field<int>(bev, "cols", file);
  CheckSize(spec.front_width, "front_image.width", file);
  CheckSize(spec.front_height, "front_image.height", file);
  CheckSize(spec.bev_rows, "bev.rows", file);
  CheckSize(spec.bev_cols, "bev.cols", file);
  spec.x_min = Field<double>(bev, "x_min", file);
  spec.x_max = Field<double>(bev, "x_max", file);
  spec.y_min = Field<double>(bev, "y_min", file);
  spec.y_max = Field<double>(bev, "y_max", file);
  spec.resolution = Field<double>(bev, "resolution", file);
  if (!(spec.x_max > spec.x_min) || !(spec.y_max > spec.y_min) || !(spec.resolution > 0)) {
    throw InputError(file, "bev: need x_max > x_min, y_max > y_min, resolution > 0");
  }
  spec.bev_from_front = ReadMatrix(doc, "bev_from_front", file);
  return spec;
}

BevGenerator BevGenerator::Load(const std::filesystem::path& onnx_path) {
  RegisterDnnLayers();
  const std::filesystem::path sidecar = onnx_path.string() + ".yaml";
  const std::string file = sidecar.string();
  if (!std::filesystem::exists(onnx_path))
    throw Error(Concat(onnx_path.string(), ": no such file"));
  const YAML::Node doc = LoadYaml(sidecar);
  BevGenerator g;
  g.path_ = onnx_path.string();
  if (!doc.IsMap()) throw InputError(file, "not a YAML mapping");
  if (Field<int>(doc, "format_version", file) != 1) {
    throw InputError(file, "unsupported format_version (expected 1)");
  }
  const YAML::Node input = doc["input"], output = doc["output"];
  if (!input || !output) throw InputError(file, "missing 'input' or 'output'");
  g.spec_.input_width = Field<int>(input, "width", file);
  g.spec_.input_height = Field<int>(input, "height", file);
  g.spec_.output_cols = Field<int>(output, "cols", file);
  g.spec_.output_rows = Field<int>(output, "rows", file);
  CheckSize(g.spec_.input_width, "input.width", file);
  CheckSize(g.spec_.input_height, "input.height", file);
  CheckSize(g.spec_.output_cols, "output.cols", file);
  CheckSize(g.spec_.output_rows, "output.rows", file);
  if (Field<int>(input, "channels", file) != 3 || Field<int>(output, "channels", file) != 3) {
    throw InputError(file, "only 3-channel models are supported");
  }
  g.spec_.bev_from_front = ReadMatrix(doc, "bev_from_front", file);
  // OpenCV warns once per node of the (registered) custom domain; keep quiet.
  const cv::utils::logging::LogLevel previous =
      cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_ERROR);
  try {
    g.net_ = cv::dnn::readNetFromONNX(g.path_);
  } catch (const cv::Exception& e) {
    cv::utils::logging::setLogLevel(previous);
    throw Error(Concat(g.path_, ": OpenCV cannot load the model: ", e.what()));
  }
  cv::utils::logging::setLogLevel(previous);
  g.net_.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  g.net_.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  const cv::Mat probe = g.RunBlob(cv::Mat(
      std::vector<int>{1, 3, g.spec_.input_height, g.spec_.input_width}, CV_32F, cv::Scalar(0)));
  if (probe.dims != 4 || probe.size[0] != 1 || probe.size[1] != 3 ||
      probe.size[2] != g.spec_.output_rows || probe.size[3] != g.spec_.output_cols) {
    throw Error(Concat(g.path_, ": network output shape does not match ", file));
  }
  return g;
}

void BevGenerator::ValidateAgainst(const GeneratorDatasetSpec& dataset) const {
  BIPM_CHECK(spec_.input_width == dataset.front_width && spec_.input_height == dataset.front_height,
             path_, ": model input ", spec_.input_width, "x", spec_.input_height,
             " but the dataset's front images are ", dataset.front_width, "x",
             dataset.front_height);
  BIPM_CHECK(spec_.output_cols == dataset.bev_cols && spec_.output_rows == dataset.bev_rows, path_,
             ": model output ", spec_.output_cols, "x", spec_.output_rows,
             " but the dataset's BEV is ", dataset.bev_cols, "x", dataset.bev_rows);
  const double error = HomographyReprojectionError(spec_.bev_from_front, dataset.bev_from_front,
                                                   dataset.bev_cols, dataset.bev_rows);
  BIPM_CHECK(error <= kMaxHomographyErrorPx, path_,
             ": model was trained for another bev_from_front than the dataset's: the BEV grid's "
             "corners and centre land up to ",
             error, " BEV px apart (limit ", kMaxHomographyErrorPx, ")");
}

cv::Mat BevGenerator::RunBlob(const cv::Mat& blob) {
  try {
    net_.setInput(blob);
    return net_.forward().clone();
  } catch (const cv::Exception& e) {
    throw Error(Concat(path_, ": inference failed: ", e.what()));
  }
}

cv::Mat BevGenerator::Run(const cv::Mat& front_bgr) {
  BIPM_CHECK(front_bgr.type() == CV_8UC3 && front_bgr.cols == spec_.input_width &&
                 front_bgr.rows == spec_.input_height,
             path_, ": expects a ", spec_.input_width, "x", spec_.input_height, " BGR image, got ",
             front_bgr.cols, "x", front_bgr.rows);
  // pixel / 127.5 - 1, BGR order kept (the network is trained on BGR).
  const cv::Mat blob = cv::dnn::blobFromImage(front_bgr, 1.0 / 127.5, cv::Size(),
                                              cv::Scalar(127.5, 127.5, 127.5), false, false);
  const cv::Mat out = RunBlob(blob);
  const int rows = out.size[2], cols = out.size[3];
  std::vector<cv::Mat> planes;
  for (int ch = 0; ch < 3; ++ch) {
    cv::Mat plane(rows, cols, CV_32F, const_cast<float*>(out.ptr<float>(0, ch)));
    cv::Mat u8;
    plane.convertTo(u8, CV_8U, 127.5, 127.5);
    planes.push_back(u8);
  }
  cv::Mat bev;
  cv::merge(planes, bev);
  return bev;
}

}  // namespace bipm
