#include "camera/sdk_model.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/error.h"
#include "core/files.h"

namespace bipm {

std::string SdkModelNameForCamera(const std::string& camera_dir) {
  std::string dir = camera_dir;
  while (!dir.empty() && dir.back() == '/') dir.pop_back();
  if (dir == "stereo/centre") return "stereo_narrow_left";
  if (dir == "stereo/left") return "stereo_wide_left";
  if (dir == "stereo/right") return "stereo_wide_right";
  if (dir == "mono_left" || dir == "mono_right" || dir == "mono_rear") return dir;
  throw Error("unknown camera directory '" + camera_dir +
              "' (expected stereo/centre|left|right or mono_left|mono_right|mono_rear)");
}

SdkIntrinsics ReadSdkIntrinsics(const std::filesystem::path& path) {
  const std::string text = ReadFileToString(path);
  std::istringstream in(text);
  std::string line;
  std::vector<std::vector<double>> rows;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string trimmed = Trim(line);
    if (trimmed.empty()) continue;
    std::istringstream fields(trimmed);
    std::vector<double> values;
    std::string field;
    while (fields >> field) {
      double value;
      if (!ParseDouble(field, &value)) {
        throw InputError(path.string(), line_number, "not a finite number: '" + field + "'");
      }
      values.push_back(value);
    }
    const size_t expected = 4;
    if (values.size() != expected) {
      throw InputError(path.string(), line_number,
                       Concat("expected ", expected, " numbers, got ", values.size()));
    }
    rows.push_back(values);
    if (rows.size() > 5) throw InputError(path.string(), line_number, "more than 5 lines");
  }
  if (rows.size() != 5) {
    throw InputError(
        path.string(),
        Concat("expected 5 lines (fx fy cx cy + 4x4 G_camera_image), got ", rows.size()));
  }
  SdkIntrinsics out;
  out.fx = rows[0][0];
  out.fy = rows[0][1];
  out.cx = rows[0][2];
  out.cy = rows[0][3];
  if (out.fx <= 0 || out.fy <= 0) throw InputError(path.string(), 1, "focal lengths must be > 0");
  Eigen::Matrix4d g;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) g(r, c) = rows[1 + r][c];
  }
  const Eigen::Matrix3d rot = g.block<3, 3>(0, 0);
  if ((rot * rot.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 ||
      std::abs(g(3, 3) - 1.0) > 1e-9) {
    throw InputError(path.string(), 2, "G_camera_image is not a rigid transform");
  }
  out.camera_from_image.matrix() = g;
  return out;
}

void WriteSdkIntrinsics(const std::filesystem::path& path, const SdkIntrinsics& intrinsics) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(6) << intrinsics.fx << " " << intrinsics.fy << " "
      << intrinsics.cx << " " << intrinsics.cy << "\n";
  const Eigen::Matrix4d g = intrinsics.camera_from_image.matrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) out << (c ? " " : "") << g(r, c);
    out << "\n";
  }
  WriteFileAtomic(path, out.str());
}

void ReadSdkLut(const std::filesystem::path& path, int width, int height,
                std::vector<double>* lut_x, std::vector<double>* lut_y) {
  BIPM_CHECK(width > 0 && height > 0 && width <= 20000 && height <= 20000, path.string(),
             ": bad image size ", width, "x", height);
  std::error_code ec;
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw InputError(path.string(), "cannot read distortion LUT: " + ec.message());
  const uintmax_t n = static_cast<uintmax_t>(width) * static_cast<uintmax_t>(height);
  if (size != 2 * n * sizeof(double)) {
    throw InputError(path.string(), Concat("distortion LUT has ", size, " bytes; a ", width, "x",
                                           height, " image needs 2*", n, "*8 = ", 2 * n * 8));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open distortion LUT");
  lut_x->resize(n);
  lut_y->resize(n);
  in.read(reinterpret_cast<char*>(lut_x->data()), static_cast<std::streamsize>(n * sizeof(double)));
  in.read(reinterpret_cast<char*>(lut_y->data()), static_cast<std::streamsize>(n * sizeof(double)));
  if (!in) throw InputError(path.string(), "short read of distortion LUT");
  static_assert(sizeof(double) == 8, "float64 expected");
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite((*lut_x)[i]) || !std::isfinite((*lut_y)[i])) {
      throw InputError(path.string(), Concat("non-finite LUT entry at index ", i, " (row ",
                                             i / width, ", col ", i % width, ")"));
    }
  }
}

void WriteSdkLut(const std::filesystem::path& path, const std::vector<double>& lut_x,
                 const std::vector<double>& lut_y) {
  BIPM_CHECK(lut_x.size() == lut_y.size(), "LUT x/y size mismatch");
  std::string bytes(2 * lut_x.size() * sizeof(double), '\0');
  std::memcpy(bytes.data(), lut_x.data(), lut_x.size() * sizeof(double));
  std::memcpy(bytes.data() + lut_x.size() * sizeof(double), lut_y.data(),
              lut_y.size() * sizeof(double));
  WriteFileAtomic(path, bytes);
}

std::unique_ptr<LutCameraModel> LoadSdkCameraModel(const std::filesystem::path& models_dir,
                                                   const std::string& model_name, int width,
                                                   int height) {
  const auto intrinsics_path = models_dir / (model_name + ".txt");
  const auto lut_path = models_dir / (model_name + "_distortion_lut.bin");
  if (!std::filesystem::exists(intrinsics_path)) {
    throw InputError(intrinsics_path.string(), "camera model file missing");
  }
  if (!std::filesystem::exists(lut_path)) {
    throw InputError(lut_path.string(), "distortion LUT missing");
  }
  const SdkIntrinsics intrinsics = ReadSdkIntrinsics(intrinsics_path);
  std::vector<double> lut_x, lut_y;
  ReadSdkLut(lut_path, width, height, &lut_x, &lut_y);
  Eigen::Matrix3d K;
  K << intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1;
  return std::make_unique<LutCameraModel>(width, height, K, intrinsics.camera_from_image.inverse(),
                                          std::move(lut_x), std::move(lut_y), model_name);
}

}  // namespace bipm
