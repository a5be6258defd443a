#include "robotcar/traversal.h"

#include <algorithm>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/extrinsics.h"
#include "robotcar/timestamps.h"

namespace bipm {
namespace {

namespace fs = std::filesystem;

void AddInputError(std::vector<Problem>* problems, const InputError& error) {
  // InputError::what() already carries file and line; keep them structured.
  std::string message = error.what();
  const std::string prefix =
      error.line() > 0 ? Concat(error.file(), ":", error.line(), ": ") : error.file() + ": ";
  if (message.rfind(prefix, 0) == 0) message = message.substr(prefix.size());
  AddProblem(problems, error.file(), error.line(), message);
}

bool IsDirectory(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

bool IsFile(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

// The frame list of a directory without a timestamps file: its <digits>.png.
std::vector<int64_t> ListPngTimestamps(const fs::path& dir) {
  std::vector<int64_t> timestamps;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::path& path = it->path();
    if (path.extension() != ".png") continue;
    int64_t timestamp = 0;
    const std::string stem = path.stem().string();
    if (!stem.empty() && std::all_of(stem.begin(), stem.end(), ::isdigit) &&
        ParseInt64(stem, &timestamp) && timestamp > 0) {
      timestamps.push_back(timestamp);
    }
  }
  std::sort(timestamps.begin(), timestamps.end());
  timestamps.erase(std::unique(timestamps.begin(), timestamps.end()), timestamps.end());
  return timestamps;
}

void AddCameraGroup(const fs::path& root, const std::string& timestamps_name,
                    const std::vector<std::string>& dirs, Traversal* traversal) {
  const fs::path timestamps_file = root / timestamps_name;
  std::vector<TimestampEntry> entries;
  bool have_entries = false;
  if (IsFile(timestamps_file)) {
    try {
      entries = ReadTimestampsFile(timestamps_file, &traversal->problems);
      have_entries = true;
    } catch (const InputError& e) {
      AddInputError(&traversal->problems, e);
    }
  }
  bool any_dir = false;
  for (const auto& dir : dirs) {
    const fs::path image_dir = root / dir;
    if (!IsDirectory(image_dir)) continue;
    any_dir = true;
    CameraStream camera;
    camera.camera_dir = dir;
    camera.image_dir = image_dir;
    if (have_entries) {
      camera.timestamps_file = timestamps_file;
      for (const auto& entry : entries) {
        camera.timestamps.push_back(entry.timestamp);
        camera.chunks.push_back(entry.chunk);
      }
    } else {
      camera.timestamps = ListPngTimestamps(image_dir);
      camera.chunks.assign(camera.timestamps.size(), 0);
      if (camera.timestamps.empty()) {
        AddProblem(&traversal->problems, image_dir.string(), 0,
                   "camera directory has no <timestamp>.png images and no usable " +
                       timestamps_name + "; camera ignored");
        continue;
      }
      AddProblem(&traversal->problems, timestamps_file.string(), 0,
                 Concat("no usable timestamps file; ", camera.timestamps.size(), " frames of ", dir,
                        " listed from the directory instead"));
    }
    traversal->cameras.push_back(std::move(camera));
  }
  if (have_entries && !any_dir) {
    AddProblem(
        &traversal->problems, timestamps_file.string(), 0,
        Concat("lists ", entries.size(), " frames but no image directory exists (looked for ",
               dirs.front(), dirs.size() > 1 ? " and others" : "", ")"));
  }
}

}  // namespace

const std::vector<std::string>& KnownCameraDirs() {
  static const std::vector<std::string> dirs = {"stereo/centre", "stereo/left", "stereo/right",
                                                "mono_left",     "mono_right",  "mono_rear"};
  return dirs;
}

const CameraStream* Traversal::FindCamera(const std::string& camera_dir) const {
  std::string dir = camera_dir;
  while (!dir.empty() && dir.back() == '/') dir.pop_back();
  for (const auto& camera : cameras) {
    if (camera.camera_dir == dir) return &camera;
  }
  return nullptr;
}

const CameraStream& Traversal::RequireCamera(const std::string& camera_dir) const {
  if (const CameraStream* camera = FindCamera(camera_dir)) return *camera;
  std::string have;
  for (const auto& camera : cameras) have += (have.empty() ? "" : ", ") + camera.camera_dir;
  throw Error(Concat(root.string(), ": no camera '", camera_dir,
                     "' (found: ", have.empty() ? "none" : have, ")"));
}

fs::path Traversal::ImagePath(const CameraStream& camera, int64_t timestamp) const {
  return camera.image_dir / (std::to_string(timestamp) + ".png");
}

Traversal OpenTraversal(const fs::path& root, const OpenTraversalOptions& options) {
  if (!IsDirectory(root)) {
    std::error_code ec;
    throw Error(Concat(root.string(), fs::exists(root, ec)
                                          ? ": not a directory"
                                          : ": traversal directory does not exist"));
  }
  Traversal traversal;
  traversal.root = root;
  AddCameraGroup(root, "stereo.timestamps", {"stereo/centre", "stereo/left", "stereo/right"},
                 &traversal);
  for (const std::string mono : {"mono_left", "mono_right", "mono_rear"}) {
    AddCameraGroup(root, mono + ".timestamps", {mono}, &traversal);
  }

  const fs::path vo_csv = root / "vo" / "vo.csv";
  if (options.read_vo && IsFile(vo_csv)) {
    try {
      traversal.vo = ReadVo(vo_csv);
      auto& problems = traversal.vo->problems;
      traversal.problems.insert(traversal.problems.end(), problems.begin(), problems.end());
    } catch (const InputError& e) {
      AddInputError(&traversal.problems, e);
    }
  }

  const fs::path ins_csv = root / "gps" / "ins.csv";
  if (options.read_ins && IsFile(ins_csv)) {
    bool extrinsics_ok = true;
    if (!options.extrinsics_dir.empty()) {
      try {
        traversal.vehicle_from_ins = ReadExtrinsics(options.extrinsics_dir / "ins.txt");
        traversal.ins_extrinsics_applied = true;
      } catch (const InputError& e) {
        AddInputError(&traversal.problems, e);
        AddProblem(&traversal.problems, ins_csv.string(), 0,
                   "not loaded: the INS extrinsics could not be read");
        extrinsics_ok = false;
      }
    }
    if (extrinsics_ok) {
      try {
        traversal.ins = ReadIns(ins_csv, traversal.vehicle_from_ins);
        auto& problems = traversal.ins->problems;
        traversal.problems.insert(traversal.problems.end(), problems.begin(), problems.end());
      } catch (const InputError& e) {
        AddInputError(&traversal.problems, e);
      }
    }
  }

  const fs::path gps_csv = root / "gps" / "gps.csv";
  if (options.read_gps && IsFile(gps_csv)) {
    try {
      traversal.gps = ReadGps(gps_csv);
      auto& problems = traversal.gps->problems;
      traversal.problems.insert(traversal.problems.end(), problems.begin(), problems.end());
    } catch (const InputError& e) {
      AddInputError(&traversal.problems, e);
    }
  }
  return traversal;
}

}  // namespace bipm
