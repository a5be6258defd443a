#include "bev/rig.h"

namespace bipm {

std::unique_ptr<BevMapper> Rig::Mapper(const Calibration& calib, const BevGrid& grid,
                                       const BevMapOptions& options) const {
  return std::make_unique<BevMapper>(camera, vehicle_from_camera, calib.road_plane, grid, ego_mask,
                                     options);
}

BayerPattern RigBayer(const Calibration& calib) {
  return calib.bayer.empty() ? DefaultBayerPattern(calib.camera_dir)
                             : ParseBayerPattern(calib.bayer);
}

Rig OpenRig(const Calibration& calib, const std::filesystem::path& traversal_root,
            const std::filesystem::path& models_dir_override) {
  Rig rig;
  rig.camera = LoadCameraModel(calib, traversal_root, models_dir_override);
  rig.bayer = RigBayer(calib);
  rig.ego_mask = BuildEgoMask(calib);
  rig.vehicle_from_camera = calib.VehicleFromCamera();
  return rig;
}

}  // namespace bipm
