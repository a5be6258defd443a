#include "synth/ground_truth_writer.h"

#include <cstdio>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "image/png_io.h"
#include "synth/ground_truth.h"
#include "synth/robotcar_writer.h"

namespace bipm {
namespace {

std::string Fixed(double value, int digits) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", digits, value);
  return buffer;
}

}  // namespace

void WriteGroundTruthFiles(const SynthScene& scene, const fs::path& gt_dir) {
  const auto& o = scene.options();
  std::ostringstream poses;
  poses << "timestamp,x,y,z,roll,pitch,yaw\n";
  for (size_t i = 0; i < scene.frame_count(); ++i) {
    const auto v = XyzRpyFromPose(scene.FrameWorldFromVehicle(i));
    poses << scene.timestamps()[i];
    for (double x : v) poses << "," << Fixed(x, 9);
    poses << "\n";
  }
  WriteFileAtomic(gt_dir / "poses.csv", poses.str());

  const RoadPlane plane = scene.road_plane();
  WriteFileAtomic(
      gt_dir / "road_plane.yaml",
      Concat("# True road plane relative to the vehicle (= stereo camera) frame,\n"
             "# RoadPlane convention: road_from_vehicle = [Ry(pitch) Rx(roll) | (0, 0, -height)].\n"
             "height: ",
             Fixed(plane.height, 9), "\npitch: ", Fixed(plane.pitch, 9),
             "\nroll: ", Fixed(plane.roll, 9), "\n"));

  const SynthGeoreference geo =
      MakeGeoreference(o.geo.origin_latitude, o.geo.origin_longitude, o.geo.origin_altitude);
  const std::string georef =
      Concat("utm_zone: ", geo.ZoneString(), "\norigin_northing: ", Fixed(geo.origin_northing, 6),
             "\norigin_easting: ", Fixed(geo.origin_easting, 6),
             "\norigin_altitude: ", Fixed(geo.origin_altitude, 6),
             "\norigin_latitude: ", Fixed(geo.origin_latitude, 10),
             "\norigin_longitude: ", Fixed(geo.origin_longitude, 10), "\n");
  WriteFileAtomic(
      gt_dir / "world.yaml",
      "# World frame: x = northing - origin_northing, y = easting - origin_easting,\n"
      "# z = origin_altitude - altitude (metres; x north, y east, z down, UTM grid axes).\n" +
          georef);

  OrthophotoGeoreference ortho;
  cv::Mat bgr, markings;
  RenderOrthophoto(scene, &ortho, &bgr, &markings);
  WritePngAtomic(gt_dir / "orthophoto.png", bgr);
  WritePngAtomic(gt_dir / "markings.png", markings);
  WriteFileAtomic(
      gt_dir / "orthophoto.yaml",
      Concat("# Road albedo seen from straight above, north up. Pixel (col c, row r) centre:\n"
             "#   world x (north) = x_max - (r + 0.5) * resolution\n"
             "#   world y (east)  = y_min + (c + 0.5) * resolution\n"
             "# markings.png has the same georeference (255 where paint).\n"
             "resolution: ",
             Fixed(ortho.resolution, 9), "\nx_max: ", Fixed(ortho.x_max, 9), "\ny_min: ",
             Fixed(ortho.y_min, 9), "\nwidth: ", ortho.width, "\nheight: ", ortho.height,
             "\nsupersample: ", o.gt.orthophoto_supersample, "\n", georef));
  WritePngAtomic(gt_dir / "bonnet_mask.png", scene.BonnetMask());
}

}  // namespace bipm
