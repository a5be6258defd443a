"""Plain, independent references for the label-quality benchmark.

Nothing here uses bipm code: the traversal is read the way a RobotCar SDK
user reads it (stereo.timestamps, vo/vo.csv chained in file order, the
models/ intrinsics + G_camera_image + distortion LUT, extrinsics/stereo.txt),
and the road plane / bonnet mask come from the synthetic traversal's gt/.

- PlainIpm: one frame, BEV cell centre -> road point -> camera -> undistorted
  pixel (intrinsics) -> raw pixel (the SDK LUT, bilinear) -> cv2.remap
  bilinear of the OpenCV-bilinear demosaiced image.
- plain stitcher: the same for every frame j = i, i+1, ... through the
  VO-chained relative pose, later frames overwrite earlier ones wherever valid
  (latest overwrite), no exposure compensation, no window limit (until the
  camera of frame j has passed the far edge of grid i, or the traversal ends).

Conventions (README.md of the project): vehicle frame x fwd, y right, z down;
SDK 6-vector xyzrpy -> R = Rz(yaw) Ry(pitch) Rx(roll);
road_from_vehicle = [Ry(pitch) Rx(roll) | (0, 0, -height)];
BEV cell (r, c) = road point x = x_max - (r + 0.5) res, y = y_min + (c + 0.5) res, z = 0.
"""
import os

import cv2
import numpy as np
import yaml

# The synthetic stereo images are Bayer GBRG (even rows G B G B, odd rows
# R G R G). OpenCV names its Bayer codes after the 2x2 block starting at
# (row 1, col 1), so GBRG is COLOR_BayerGR2BGR. Verified against the ground
# truth by bayer_check() (the label-quality script prints it each run).
BAYER_CODES = {
    "BayerBG2BGR": cv2.COLOR_BayerBG2BGR,
    "BayerGB2BGR": cv2.COLOR_BayerGB2BGR,
    "BayerRG2BGR": cv2.COLOR_BayerRG2BGR,
    "BayerGR2BGR": cv2.COLOR_BayerGR2BGR,
}
GBRG_CODE = "BayerGR2BGR"


def rot_rpy(roll, pitch, yaw):
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz, ry, rx


def se3_from_xyzrpy(v):
    x, y, z, roll, pitch, yaw = [float(a) for a in v]
    rz, ry, rx = rot_rpy(roll, pitch, yaw)
    t = np.eye(4)
    t[:3, :3] = rz @ ry @ rx
    t[:3, 3] = (x, y, z)
    return t


def read_timestamps(trav):
    out = []
    with open(os.path.join(trav, "stereo.timestamps")) as f:
        for line in f:
            parts = line.split()
            if parts:
                out.append(int(parts[0]))
    return out


def read_vo_abs(trav):
    """SDK chaining: abs_k = abs_{k-1} * rel_k assigned to source_timestamp;
    the first row's destination timestamp is the identity."""
    poses = {}
    cur = np.eye(4)
    with open(os.path.join(trav, "vo", "vo.csv")) as f:
        header = f.readline()
        assert header.startswith("source_timestamp"), header
        first = True
        for line in f:
            p = line.strip().split(",")
            if len(p) < 8:
                continue
            src, dst = int(p[0]), int(p[1])
            if first:
                poses[dst] = np.eye(4)
                first = False
            cur = cur @ se3_from_xyzrpy(p[2:8])
            poses[src] = cur.copy()
    return poses


class Camera:
    def __init__(self, trav, sdk_name="stereo_narrow_left"):
        mdir = os.path.join(trav, "models")
        with open(os.path.join(mdir, sdk_name + ".txt")) as f:
            rows = [[float(x) for x in line.split()] for line in f if line.strip()]
        self.fx, self.fy, self.cx, self.cy = rows[0][:4]
        self.camera_from_image = np.array(rows[1:5])
        self.image_from_camera = np.linalg.inv(self.camera_from_image)
        lut = np.fromfile(os.path.join(mdir, sdk_name + "_distortion_lut.bin"), dtype="<f8")
        n = lut.size // 2
        ext = os.path.join(trav, "extrinsics", "stereo.txt")
        self.vehicle_from_camera = np.eye(4)
        if os.path.exists(ext):
            with open(ext) as f:
                vals = f.read().split()
            self.vehicle_from_camera = se3_from_xyzrpy(vals[:6])
        # image size: from the first image
        self.lut_n = n
        self.lutx_flat = lut[:n]
        self.luty_flat = lut[n:]
        self.width = None
        self.height = None

    def set_size(self, w, h):
        assert w * h == self.lut_n, "LUT size does not match the image"
        self.width, self.height = w, h
        self.lutx = self.lutx_flat.reshape(h, w).astype(np.float32)
        self.luty = self.luty_flat.reshape(h, w).astype(np.float32)


class Traversal:
    def __init__(self, trav, bayer_code=GBRG_CODE):
        self.dir = trav
        self.timestamps = read_timestamps(trav)
        self.index = {t: k for k, t in enumerate(self.timestamps)}
        self.vo = read_vo_abs(trav)
        self.cam = Camera(trav)
        img0 = self.raw(self.timestamps[0])
        self.cam.set_size(img0.shape[1], img0.shape[0])
        self.bayer_code = bayer_code
        with open(os.path.join(trav, "gt", "road_plane.yaml")) as f:
            rp = yaml.safe_load(f)
        self.height, self.pitch, self.roll = float(rp["height"]), float(rp["pitch"]), float(rp["roll"])
        _, ry, rx = rot_rpy(self.roll, self.pitch, 0.0)
        rfv = np.eye(4)
        rfv[:3, :3] = ry @ rx
        rfv[:3, 3] = (0, 0, -self.height)
        self.road_from_vehicle = rfv
        self.vehicle_from_road = np.linalg.inv(rfv)
        bm = os.path.join(trav, "gt", "bonnet_mask.png")
        self.bonnet = None
        if os.path.exists(bm):
            m = cv2.imread(bm, cv2.IMREAD_GRAYSCALE)
            if m is not None and m.any():
                self.bonnet = m > 0

    def raw(self, ts):
        return cv2.imread(os.path.join(self.dir, "stereo", "centre", "%d.png" % ts), cv2.IMREAD_GRAYSCALE)

    def bgr(self, ts, code=None):
        code = BAYER_CODES[code or self.bayer_code]
        return cv2.cvtColor(self.raw(ts), code)

    def vj_from_vi(self, ti, tj):
        return np.linalg.inv(self.vo[tj]) @ self.vo[ti]

    def camera_x_in_road_i(self, ti, tj):
        """x (ahead) of camera j's centre in road frame i."""
        p = self.road_from_vehicle @ np.linalg.inv(self.vj_from_vi(ti, tj)) @ self.cam.vehicle_from_camera[:, 3]
        return p[0]


class Grid:
    def __init__(self, x_min=4.0, x_max=36.0, y_min=-8.0, y_max=8.0, res=0.05):
        self.x_min, self.x_max, self.y_min, self.y_max, self.res = x_min, x_max, y_min, y_max, res
        self.rows = int(round((x_max - x_min) / res))
        self.cols = int(round((y_max - y_min) / res))
        r, c = np.mgrid[0:self.rows, 0:self.cols]
        self.x = x_max - (r + 0.5) * res
        self.y = y_min + (c + 0.5) * res
        n = self.rows * self.cols
        self.p_road = np.stack([self.x.ravel(), self.y.ravel(), np.zeros(n), np.ones(n)])


def map_cells(trav, grid, ti, tj):
    """Raw-image position (mapx, mapy, float32, rows x cols) of every cell of
    grid i seen by frame j, and validity."""
    cam = trav.cam
    p_road = grid.p_road
    img_from_road_i = (cam.image_from_camera @ np.linalg.inv(cam.vehicle_from_camera)
                       @ trav.vj_from_vi(ti, tj) @ trav.vehicle_from_road)
    p = img_from_road_i @ p_road
    z = p[2]
    valid = z > 0.1
    zs = np.where(valid, z, 1.0)
    u = cam.fx * p[0] / zs + cam.cx
    v = cam.fy * p[1] / zs + cam.cy
    w, h = cam.width, cam.height
    valid &= (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    u = np.where(valid, u, 0).astype(np.float32).reshape(grid.rows, grid.cols)
    v = np.where(valid, v, 0).astype(np.float32).reshape(grid.rows, grid.cols)
    # SDK LUT: undistorted pixel -> raw position, bilinear between the entries.
    rx = cv2.remap(cam.lutx, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
    ry = cv2.remap(cam.luty, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
    valid &= (rx >= 0) & (rx <= w - 1) & (ry >= 0) & (ry <= h - 1)
    if trav.bonnet is not None:
        # exclude cells whose bilinear taps touch the bonnet
        x0 = np.clip(np.floor(rx).astype(np.int64), 0, w - 1)
        y0 = np.clip(np.floor(ry).astype(np.int64), 0, h - 1)
        x1 = np.minimum(x0 + 1, w - 1)
        y1 = np.minimum(y0 + 1, h - 1)
        b = trav.bonnet
        on = b[y0, x0] | b[y0, x1] | b[y1, x0] | b[y1, x1]
        valid &= ~on
    return (rx.reshape(grid.rows, grid.cols), ry.reshape(grid.rows, grid.cols),
            valid.reshape(grid.rows, grid.cols))


def sample(img, mapx, mapy):
    return cv2.remap(img, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def plain_ipm(trav, grid, ti, code=None):
    img = trav.bgr(ti, code)
    mx, my, valid = map_cells(trav, grid, ti, ti)
    out = sample(img, mx, my)
    out[~valid] = 0
    return out, valid


def window(trav, grid, ti):
    """Candidate frames of label ti: j = i, i+1, ... until camera j has passed
    the far edge (x_road > x_max) or the traversal / VO ends."""
    k = trav.index[ti]
    js = []
    for tj in trav.timestamps[k:]:
        if tj not in trav.vo:
            break
        if trav.camera_x_in_road_i(ti, tj) > grid.x_max:
            break
        js.append(tj)
    return js


def passes_far_edge(trav, grid, ti):
    last = trav.timestamps[-1]
    if last not in trav.vo:
        return False
    return trav.camera_x_in_road_i(ti, last) > grid.x_max


def plain_stitch_many(trav, grid, label_ts, progress=None):
    """Plain latest-overwrite stitcher for several labels, streaming the frames
    once (each frame demosaiced once). Returns {ti: (bgr, covered, prov)}."""
    wins = {ti: window(trav, grid, ti) for ti in label_ts}
    need = sorted(set(tj for w in wins.values() for tj in w))
    acc = {ti: (np.zeros((grid.rows, grid.cols, 3), np.uint8),
                np.zeros((grid.rows, grid.cols), bool),
                np.full((grid.rows, grid.cols), -1, np.int32)) for ti in label_ts}
    for tj in need:
        users = [ti for ti in label_ts if tj in wins[ti]]
        img = trav.bgr(tj)
        for ti in users:
            mx, my, valid = map_cells(trav, grid, ti, tj)
            s = sample(img, mx, my)
            out, cov, prov = acc[ti]
            out[valid] = s[valid]
            cov |= valid
            prov[valid] = trav.index[tj] - trav.index[ti]
    return acc, wins


def read_gt_poses(trav):
    out = {}
    with open(os.path.join(trav, "gt", "poses.csv")) as f:
        f.readline()
        for line in f:
            p = line.strip().split(",")
            if len(p) >= 7:
                out[int(p[0])] = se3_from_xyzrpy(p[1:7])
    return out


def gt_from_orthophoto(trav, grid, ti, poses=None):
    """Independent check of the ground truth: gt/orthophoto.png (world albedo,
    north up) sampled bilinearly at the world points of grid i's cells through
    gt/poses.csv (world_from_vehicle) and the true road plane."""
    poses = poses or read_gt_poses(trav.dir)
    with open(os.path.join(trav.dir, "gt", "orthophoto.yaml")) as f:
        geo = yaml.safe_load(f)
    ortho = cv2.imread(os.path.join(trav.dir, "gt", "orthophoto.png"), cv2.IMREAD_COLOR)
    n = grid.rows * grid.cols
    p_road = np.stack([grid.x.ravel(), grid.y.ravel(), np.zeros(n), np.ones(n)])
    pw = poses[ti] @ trav.vehicle_from_road @ p_road
    res = float(geo["resolution"])
    col = (pw[1] - float(geo["y_min"])) / res - 0.5
    row = (float(geo["x_max"]) - pw[0]) / res - 0.5
    return sample(ortho, col.astype(np.float32).reshape(grid.rows, grid.cols),
                  row.astype(np.float32).reshape(grid.rows, grid.cols))
