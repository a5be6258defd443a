# bipm calibration for traversals rendered by `bipm synth` (demo preset,
# 1280x960). The camera model is the traversal's own models/ directory (the
# default when camera.model.models_dir is ""), the road plane is the TRUE one
# of the synth defaults (gt/road_plane.yaml: height 1.62, pitch -0.055, roll
# 0.008), so this file gives the ideal homography IPM. For the test preset
# (320x240) use calib/synth/test.yaml.

camera:
  dir: "stereo/centre"  # camera directory in the traversal
  width: 1280  # raw image size, pixels
  height: 960
  bayer: "GBRG"  # GBRG|RGGB|BGGR|GRBG, "" = camera default
  demosaic: "malvar"  # bilinear|vng|edge-aware|malvar (docs/demosaic.md)
  model:
    kind: "sdk"  # sdk (models/<name>.txt + LUT) | opencv
    sdk_name: "stereo_narrow_left"  # "" = SDK name for camera.dir
    models_dir: ""  # "" = --models-dir, else <traversal>/models
    opencv_yaml: ""  # for kind opencv
    intrinsics: [964.828979, 964.828979, 643.788025, 484.40799]  # expected fx fy cx cy, checked on load
  vehicle_from_camera: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # x y z roll pitch yaw (m, rad)
road_plane:  # relative to the vehicle frame
  height: 1.62  # m, vehicle origin down to the road
  pitch: -0.055  # rad, nose-up positive
  roll: 0.008  # rad
bev:  # grid in the road frame; row 0 = far edge, columns to the right
  x_min: 4.0  # m ahead, near edge
  x_max: 29.6  # m ahead, far edge
  y_min: -6.4  # m, left edge
  y_max: 6.4  # m, right edge
  resolution: 0.05  # m per BEV pixel
  multiple_of: 16  # rows and cols must be multiples
ego_mask:  # raw-image pixels showing the ego vehicle
  bonnet_row: 880  # rows >= this are ego, -1 = none
  polygon: []  # [[u, v], ...] raw pixels
  png: ""  # raw-size mask PNG, nonzero = ego
