# bipm calibration for traversals rendered by `bipm synth` (test preset,
# 320x240). The camera model is the traversal's own models/ directory (the
# default when camera.model.models_dir is ""), the road plane is the TRUE one
# of the synth defaults (gt/road_plane.yaml: height 1.62, pitch -0.055, roll
# 0.008), so this file gives the ideal homography IPM. The grid is a small
# 128 x 64 one (0.125 m cells) fit for 320x240 images.

camera:
  dir: "stereo/centre"  # camera directory in the traversal
  width: 320  # raw image size, pixels
  height: 240
  bayer: "GBRG"  # GBRG|RGGB|BGGR|GRBG, "" = camera default
  demosaic: "malvar"  # bilinear|vng|edge-aware|malvar (docs/demosaic.md)
  model:
    kind: "sdk"  # sdk (models/<name>.txt + LUT) | opencv
    sdk_name: "stereo_narrow_left"  # "" = SDK name for camera.dir
    models_dir: ""  # "" = --models-dir, else <traversal>/models
    opencv_yaml: ""  # for kind opencv
    intrinsics: []  # expected fx fy cx cy, [] = not checked
  vehicle_from_camera: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # x y z roll pitch yaw (m, rad)
road_plane:  # relative to the vehicle frame
  height: 1.62  # m, vehicle origin down to the road
  pitch: -0.055  # rad, nose-up positive
  roll: 0.008  # rad
bev:  # grid in the road frame; row 0 = far edge, columns to the right
  x_min: 4.0  # m ahead, near edge
  x_max: 20.0  # m ahead, far edge
  y_min: -4.0  # m, left edge
  y_max: 4.0  # m, right edge
  resolution: 0.125  # m per BEV pixel
  multiple_of: 16  # rows and cols must be multiples
ego_mask:  # raw-image pixels showing the ego vehicle
  bonnet_row: 220  # rows >= this are ego, -1 = none
  polygon: []  # [[u, v], ...] raw pixels
  png: ""  # raw-size mask PNG, nonzero = ego
