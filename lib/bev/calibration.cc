#include "bev/calibration.h"

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "core/files.h"

namespace bipm {
namespace {

// Shortest text that reads back as the same double.
std::string Num(double value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  std::string text(buffer, result.ptr);
  if (text.find_first_of(".eEn") == std::string::npos) text += ".0";
  return text;
}

std::string Quote(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    const auto byte = static_cast<unsigned char>(c);
    if (byte < 0x20 || byte == 0x7f) {
      // YAML folds raw line breaks and rejects other control characters in a
      // double-quoted scalar: escape them so the file reads back unchanged.
      static const char* kHex = "0123456789abcdef";
      out += "\\x";
      out += kHex[byte >> 4];
      out += kHex[byte & 15];
      continue;
    }
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

// Parse context: the file name for messages; every map's keys are checked.
class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void Fail(const YAML::Node& node, const std::string& what) const {
    const int64_t line = node.Mark().line >= 0 ? node.Mark().line + 1 : 0;
    throw InputError(file_, line, what);
  }
  void CheckKeys(const YAML::Node& map, const std::string& where,
                 const std::set<std::string>& known) const {
    if (!map.IsMap()) Fail(map, Concat("'", where, "' must be a map"));
    for (const auto& entry : map) {
      // A YAML complex key ("? {a: 1}") is not a name; as<string> would throw
      // yaml-cpp's own exception instead of an InputError naming the file.
      if (!entry.first.IsScalar())
        Fail(entry.first, Concat("'", where, "' has a key that is not a name"));
      const std::string key = entry.first.as<std::string>();
      if (!known.count(key)) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        Fail(entry.first, Concat("unknown key '", where.empty() ? "" : where + ".", key,
                                 "' (known: ", list, ")"));
      }
    }
  }
  template <typename T>
  void Get(const YAML::Node& map, const std::string& key, const std::string& where,
           T* value) const {
    const YAML::Node node = map[key];
    if (!node) return;  // keep the default
    try {
      *value = node.as<T>();
    } catch (const YAML::Exception&) {
      Fail(node, Concat("'", where, ".", key, "' has a bad value"));
    }
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(*value)) Fail(node, Concat("'", where, ".", key, "' is not finite"));
    }
  }
  template <size_t N>
  void GetArray(const YAML::Node& map, const std::string& key, const std::string& where,
                std::array<double, N>* value) const {
    const YAML::Node node = map[key];
    if (!node) return;
    if (!node.IsSequence() || node.size() != N) {
      Fail(node, Concat("'", where, ".", key, "' must be a list of ", N, " numbers"));
    }
    for (size_t i = 0; i < N; ++i) {
      try {
        (*value)[i] = node[i].as<double>();
      } catch (const YAML::Exception&) {
        Fail(node, Concat("'", where, ".", key, "' must be a list of ", N, " numbers"));
      }
      if (!std::isfinite((*value)[i])) Fail(node, Concat("'", where, ".", key, "' is not finite"));
    }
  }

 private:
  std::string file_;
};

Calibration FromNode(const YAML::Node& root, const std::string& file, const fs::path& base_dir) {
  Reader reader(file);
  Calibration calib;
  calib.base_dir = base_dir;
  if (!root || root.IsNull()) throw InputError(file, "calibration file is empty");
  reader.CheckKeys(root, "", {"camera", "road_plane", "bev", "ego_mask"});
  if (const YAML::Node camera = root["camera"]) {
    reader.CheckKeys(
        camera, "camera",
        {"dir", "width", "height", "bayer", "demosaic", "model", "vehicle_from_camera"});
    reader.Get(camera, "dir", "camera", &calib.camera_dir);
    reader.Get(camera, "width", "camera", &calib.image_width);
    reader.Get(camera, "height", "camera", &calib.image_height);
    reader.Get(camera, "bayer", "camera", &calib.bayer);
    if (const YAML::Node demosaic = camera["demosaic"]) {
      std::string name;
      reader.Get(camera, "demosaic", "camera", &name);
      try {
        calib.demosaic = ParseDemosaicMethod(name);
      } catch (const Error& e) {
        reader.Fail(demosaic, Concat("'camera.demosaic': ", e.what()));
      }
    }
    reader.GetArray(camera, "vehicle_from_camera", "camera", &calib.vehicle_from_camera);
    if (const YAML::Node model = camera["model"]) {
      reader.CheckKeys(model, "camera.model",
                       {"kind", "sdk_name", "models_dir", "opencv_yaml", "intrinsics"});
      reader.Get(model, "kind", "camera.model", &calib.model.kind);
      reader.Get(model, "sdk_name", "camera.model", &calib.model.sdk_name);
      reader.Get(model, "models_dir", "camera.model", &calib.model.models_dir);
      reader.Get(model, "opencv_yaml", "camera.model", &calib.model.opencv_yaml);
      const YAML::Node intrinsics = model["intrinsics"];
      if (intrinsics && !intrinsics.IsNull() &&
          !(intrinsics.IsSequence() && intrinsics.size() == 0)) {
        std::array<double, 4> values{};
        reader.GetArray(model, "intrinsics", "camera.model", &values);
        calib.model.intrinsics = values;
      }
    }
  }
  if (const YAML::Node plane = root["road_plane"]) {
    reader.CheckKeys(plane, "road_plane", {"height", "pitch", "roll"});
    reader.Get(plane, "height", "road_plane", &calib.road_plane.height);
    reader.Get(plane, "pitch", "road_plane", &calib.road_plane.pitch);
    reader.Get(plane, "roll", "road_plane", &calib.road_plane.roll);
  }
  if (const YAML::Node bev = root["bev"]) {
    reader.CheckKeys(bev, "bev", {"x_min", "x_max", "y_min", "y_max", "resolution", "multiple_of"});
    reader.Get(bev, "x_min", "bev", &calib.grid.x_min);
    reader.Get(bev, "x_max", "bev", &calib.grid.x_max);
    reader.Get(bev, "y_min", "bev", &calib.grid.y_min);
    reader.Get(bev, "y_max", "bev", &calib.grid.y_max);
    reader.Get(bev, "resolution", "bev", &calib.grid.resolution);
    reader.Get(bev, "multiple_of", "bev", &calib.grid_multiple_of);
  }
  if (const YAML::Node ego = root["ego_mask"]) {
    reader.CheckKeys(ego, "ego_mask", {"bonnet_row", "polygon", "png"});
    reader.Get(ego, "bonnet_row", "ego_mask", &calib.ego_mask.bonnet_row);
    reader.Get(ego, "png", "ego_mask", &calib.ego_mask.png);
    if (const YAML::Node polygon = ego["polygon"]) {
      if (!polygon.IsSequence())
        reader.Fail(polygon, "'ego_mask.polygon' must be a list of [u, v]");
      if (polygon.size() > 100000) reader.Fail(polygon, "'ego_mask.polygon' has too many vertices");
      for (const auto& vertex : polygon) {
        if (!vertex.IsSequence() || vertex.size() != 2) {
          reader.Fail(vertex, "'ego_mask.polygon' entries must be [u, v]");
        }
        std::array<double, 2> uv{};
        try {
          uv = {vertex[0].as<double>(), vertex[1].as<double>()};
        } catch (const YAML::Exception&) {
          reader.Fail(vertex, "'ego_mask.polygon' entries must be [u, v] numbers");
        }
        if (!std::isfinite(uv[0]) || !std::isfinite(uv[1])) {
          reader.Fail(vertex, "'ego_mask.polygon' vertex is not finite");
        }
        calib.ego_mask.polygon.push_back(uv);
      }
    }
  }
  return calib;
}

std::string ErrorText(const Calibration& calib, const std::string& what) {
  (void)calib;
  return "calibration: " + what;
}

}  // namespace

void Calibration::Validate() const {
  BIPM_CHECK(!camera_dir.empty(), ErrorText(*this, "camera.dir is empty"));
  BIPM_CHECK(image_width >= 2 && image_height >= 2 && image_width <= 20000 && image_height <= 20000,
             "calibration: camera.width/height must be in [2, 20000], got ", image_width, "x",
             image_height);
  static const std::set<std::string> kBayer = {"", "GBRG", "RGGB", "BGGR", "GRBG"};
  BIPM_CHECK(kBayer.count(bayer),
             "calibration: camera.bayer must be GBRG, RGGB, BGGR, GRBG or \"\", got '", bayer, "'");
  BIPM_CHECK(model.kind == "sdk" || model.kind == "opencv",
             "calibration: camera.model.kind must be sdk or opencv, got '", model.kind, "'");
  BIPM_CHECK(model.kind != "opencv" || !model.opencv_yaml.empty(),
             "calibration: camera.model.kind is opencv but camera.model.opencv_yaml is empty");
  if (model.intrinsics) {
    for (const double v : *model.intrinsics) {
      BIPM_CHECK(std::isfinite(v) && v > 0,
                 "calibration: camera.model.intrinsics must be positive");
    }
  }
  for (const double v : vehicle_from_camera) {
    BIPM_CHECK(std::isfinite(v), "calibration: camera.vehicle_from_camera is not finite");
  }
  try {
    road_plane.Validate();
  } catch (const Error& e) {
    throw Error(Concat("calibration: road_plane: ", e.what()));
  }
  BIPM_CHECK(grid_multiple_of >= 1 && grid_multiple_of <= 1024,
             "calibration: bev.multiple_of must be in [1, 1024], got ", grid_multiple_of);
  try {
    grid.Validate(grid_multiple_of);
  } catch (const Error& e) {
    throw Error(Concat("calibration: bev: ", e.what()));
  }
  BIPM_CHECK(ego_mask.bonnet_row >= -1 && ego_mask.bonnet_row <= image_height,
             "calibration: ego_mask.bonnet_row must be -1 or in [0, camera.height], got ",
             ego_mask.bonnet_row);
  BIPM_CHECK(ego_mask.polygon.empty() || ego_mask.polygon.size() >= 3,
             "calibration: ego_mask.polygon needs at least 3 vertices");
}

fs::path Calibration::Resolve(const std::string& path) const {
  const fs::path p(path);
  if (p.is_absolute() || base_dir.empty()) return p;
  return base_dir / p;
}

std::string CalibrationToYaml(const Calibration& c) {
  std::ostringstream out;
  const auto& v = c.vehicle_from_camera;
  out << "camera:\n"
      << "  dir: " << Quote(c.camera_dir) << "  # camera directory in the traversal\n"
      << "  width: " << c.image_width << "  # raw image size, pixels\n"
      << "  height: " << c.image_height << "\n"
      << "  bayer: " << Quote(c.bayer) << "  # GBRG|RGGB|BGGR|GRBG, \"\" = camera default\n"
      << "  demosaic: " << Quote(DemosaicMethodName(c.demosaic))
      << "  # bilinear|vng|edge-aware|malvar\n"
      << "  model:\n"
      << "    kind: " << Quote(c.model.kind) << "  # sdk (models/<name>.txt + LUT) | opencv\n"
      << "    sdk_name: " << Quote(c.model.sdk_name) << "  # \"\" = SDK name for camera.dir\n"
      << "    models_dir: " << Quote(c.model.models_dir)
      << "  # \"\" = --models-dir, else <traversal>/models\n"
      << "    opencv_yaml: " << Quote(c.model.opencv_yaml) << "  # for kind opencv\n";
  if (c.model.intrinsics) {
    const auto& k = *c.model.intrinsics;
    out << "    intrinsics: [" << Num(k[0]) << ", " << Num(k[1]) << ", " << Num(k[2]) << ", "
        << Num(k[3]) << "]  # expected fx fy cx cy, checked on load\n";
  } else {
    out << "    intrinsics: []  # expected fx fy cx cy, [] = not checked\n";
  }
  out << "  vehicle_from_camera: [" << Num(v[0]) << ", " << Num(v[1]) << ", " << Num(v[2]) << ", "
      << Num(v[3]) << ", " << Num(v[4]) << ", " << Num(v[5])
      << "]  # x y z roll pitch yaw (m, rad)\n"
      << "road_plane:  # relative to the vehicle frame\n"
      << "  height: " << Num(c.road_plane.height) << "  # m, vehicle origin down to the road\n"
      << "  pitch: " << Num(c.road_plane.pitch) << "  # rad, nose-up positive\n"
      << "  roll: " << Num(c.road_plane.roll) << "  # rad\n"
      << "bev:  # grid in the road frame; row 0 = far edge, columns to the right\n"
      << "  x_min: " << Num(c.grid.x_min) << "  # m ahead, near edge\n"
      << "  x_max: " << Num(c.grid.x_max) << "  # m ahead, far edge\n"
      << "  y_min: " << Num(c.grid.y_min) << "  # m, left edge\n"
      << "  y_max: " << Num(c.grid.y_max) << "  # m, right edge\n"
      << "  resolution: " << Num(c.grid.resolution) << "  # m per BEV pixel\n"
      << "  multiple_of: " << c.grid_multiple_of << "  # rows and cols must be multiples\n"
      << "ego_mask:  # raw-image pixels showing the ego vehicle\n"
      << "  bonnet_row: " << c.ego_mask.bonnet_row << "  # rows >= this are ego, -1 = none\n"
      << "  polygon: [";
  for (size_t i = 0; i < c.ego_mask.polygon.size(); ++i) {
    out << (i ? ", " : "") << "[" << Num(c.ego_mask.polygon[i][0]) << ", "
        << Num(c.ego_mask.polygon[i][1]) << "]";
  }
  out << "]  # [[u, v], ...] raw pixels\n"
      << "  png: " << Quote(c.ego_mask.png) << "  # raw-size mask PNG, nonzero = ego\n";
  return out.str();
}

Calibration CalibrationFromYaml(const std::string& text, const std::string& file_name,
                                const fs::path& base_dir) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw InputError(file_name, e.mark.line + 1, Concat("YAML syntax error: ", e.msg));
  }
  Calibration calib = FromNode(root, file_name, base_dir);
  // Leading comment block: the first lines starting with '#'.
  std::istringstream lines(text);
  std::string line, comment;
  while (std::getline(lines, line) && !line.empty() && line[0] == '#') comment += line + "\n";
  calib.leading_comment = comment;
  try {
    calib.Validate();
  } catch (const InputError&) {
    throw;
  } catch (const Error& e) {
    throw InputError(file_name, e.what());
  }
  return calib;
}

Calibration LoadCalibration(const fs::path& path) {
  const std::string text = ReadFileToString(path);
  fs::path base = path.parent_path();
  if (base.empty()) base = ".";
  return CalibrationFromYaml(text, path.string(), base);
}

void SaveCalibration(const fs::path& path, const Calibration& calib,
                     const std::string& comment_block) {
  calib.Validate();
  std::string text;
  std::istringstream lines(comment_block);
  std::string line;
  while (std::getline(lines, line))
    text += (!line.empty() && line[0] == '#') ? line + "\n" : "# " + line + "\n";
  if (!text.empty()) text += "\n";
  text += CalibrationToYaml(calib);
  WriteFileAtomic(path, text);
}

void ApplyOverride(Calibration* calib, const std::string& key_value) {
  const size_t eq = key_value.find('=');
  BIPM_CHECK(eq != std::string::npos && eq > 0, "calibration override '", key_value,
             "' is not key=value (e.g. road_plane.pitch=-0.05)");
  const std::string key = Trim(key_value.substr(0, eq));
  const std::string value = key_value.substr(eq + 1);
  YAML::Node root = YAML::Load(CalibrationToYaml(*calib));
  const std::vector<std::string> parts = SplitString(key, '.');
  // Walk to the parent map; each part must already exist (the emitter writes
  // every key), so a typo is an unknown key.
  std::vector<YAML::Node> chain{root};
  for (size_t i = 0; i + 1 < parts.size(); ++i) {
    YAML::Node next = chain.back()[parts[i]];
    BIPM_CHECK(next && next.IsMap(), "calibration override: unknown key '", key, "'");
    chain.push_back(next);
  }
  BIPM_CHECK(chain.back()[parts.back()], "calibration override: unknown key '", key, "'");
  YAML::Node parsed;
  try {
    parsed = YAML::Load(value);
  } catch (const YAML::Exception& e) {
    throw Error(Concat("calibration override '", key_value, "': bad value: ", e.what()));
  }
  if (!parsed || parsed.IsNull()) parsed = YAML::Node(value);  // e.g. "models_dir="
  chain.back()[parts.back()] = parsed;
  Calibration updated;
  try {
    updated = FromNode(root, "--set " + key_value, calib->base_dir);
    updated.Validate();
  } catch (const Error& e) {
    throw Error(Concat("calibration override '", key_value, "': ", e.what()));
  }
  updated.leading_comment = calib->leading_comment;
  *calib = updated;
}

fs::path ResolveModelsDir(const Calibration& calib, const fs::path& traversal_root,
                          const fs::path& models_dir_override) {
  if (!models_dir_override.empty()) return models_dir_override;
  if (!calib.model.models_dir.empty()) return calib.Resolve(calib.model.models_dir);
  return traversal_root / "models";
}

std::shared_ptr<CameraModel> LoadCameraModel(const Calibration& calib,
                                             const fs::path& traversal_root,
                                             const fs::path& models_dir_override) {
  calib.Validate();
  std::shared_ptr<CameraModel> camera;
  if (calib.model.kind == "sdk") {
    const std::string name = calib.model.sdk_name.empty() ? SdkModelNameForCamera(calib.camera_dir)
                                                          : calib.model.sdk_name;
    const fs::path dir = ResolveModelsDir(calib, traversal_root, models_dir_override);
    camera = LoadSdkCameraModel(dir, name, calib.image_width, calib.image_height);
  } else {
    camera = OpencvCameraModel::FromYaml(calib.Resolve(calib.model.opencv_yaml).string());
    BIPM_CHECK(camera->width() == calib.image_width && camera->height() == calib.image_height,
               "calibration: ", calib.model.opencv_yaml, " is for ", camera->width(), "x",
               camera->height(), " images, camera.width/height say ", calib.image_width, "x",
               calib.image_height);
  }
  if (calib.model.intrinsics) {
    const auto& k = *calib.model.intrinsics;
    const Eigen::Matrix3d& K = camera->K();
    const double expected[4] = {k[0], k[1], k[2], k[3]};
    const double actual[4] = {K(0, 0), K(1, 1), K(0, 2), K(1, 2)};
    for (int i = 0; i < 4; ++i) {
      BIPM_CHECK(std::abs(expected[i] - actual[i]) <= 1e-3, "calibration: the camera model (",
                 camera->Describe(),
                 ") does not have the intrinsics camera.model.intrinsics expects (fx fy cx cy = ",
                 k[0], " ", k[1], " ", k[2], " ", k[3], "); wrong models directory?");
    }
  }
  return camera;
}

cv::Mat BuildEgoMask(const Calibration& calib) {
  cv::Mat mask = cv::Mat::zeros(calib.image_height, calib.image_width, CV_8UC1);
  if (calib.ego_mask.bonnet_row >= 0 && calib.ego_mask.bonnet_row < calib.image_height) {
    mask.rowRange(calib.ego_mask.bonnet_row, calib.image_height).setTo(255);
  }
  if (!calib.ego_mask.polygon.empty()) {
    std::vector<cv::Point> points;
    // Fixed point with 8 fractional bits keeps sub-pixel vertices.
    for (const auto& uv : calib.ego_mask.polygon) {
      points.emplace_back(static_cast<int>(std::lround(uv[0] * 256)),
                          static_cast<int>(std::lround(uv[1] * 256)));
    }
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{points}, cv::Scalar(255), cv::LINE_8, 8);
  }
  if (!calib.ego_mask.png.empty()) {
    const fs::path path = calib.Resolve(calib.ego_mask.png);
    const cv::Mat png = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
    if (png.empty()) throw InputError(path.string(), "cannot read the ego-mask PNG");
    if (png.cols != calib.image_width || png.rows != calib.image_height) {
      throw InputError(path.string(),
                       Concat("ego mask is ", png.cols, "x", png.rows, ", the camera is ",
                              calib.image_width, "x", calib.image_height));
    }
    mask.setTo(255, png != 0);
  }
  return mask;
}

}  // namespace bipm
