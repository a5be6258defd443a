# bipm calibration: Oxford RobotCar, Bumblebee XB3 stereo centre camera
# (stereo/centre images, SDK model stereo_narrow_left, 1280x960).
#
# The camera model comes from the RobotCar SDK's models/ directory
# (stereo_narrow_left.txt and stereo_narrow_left_distortion_lut.bin): pass
# `--models-dir /path/to/robotcar-dataset-sdk/models` (or set
# camera.model.models_dir); the intrinsics below are the SDK's values and are
# checked against the loaded model so that a wrong directory is caught.
# The vehicle frame IS the stereo frame, so vehicle_from_camera is zero.
#
# The road plane (height, pitch, roll) is an INITIAL GUESS: `bipm calibrate`
# refines it from a traversal. The bonnet row is a guess too; check it on an
# image. Override any value on the command line: --set road_plane.pitch=-0.08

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
  height: 1.6  # m, vehicle origin down to the road
  pitch: -0.06  # rad, nose-up positive
  roll: 0.0  # rad
bev:  # grid in the road frame; row 0 = far edge, columns to the right
  x_min: 4.0  # m ahead, near edge
  x_max: 29.6  # m ahead, far edge
  y_min: -6.4  # m, left edge
  y_max: 6.4  # m, right edge
  resolution: 0.05  # m per BEV pixel
  multiple_of: 16  # rows and cols must be multiples
ego_mask:  # raw-image pixels showing the ego vehicle
  bonnet_row: 860  # rows >= this are ego, -1 = none
  polygon: []  # [[u, v], ...] raw pixels
  png: ""  # raw-size mask PNG, nonzero = ego
