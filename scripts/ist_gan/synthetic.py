"""Writes a tiny synthetic paired dataset in the layout of docs/generator.md
(for tests): a textured road with lane markings seen by a pitched pinhole
camera. Usage: synthetic.py OUT_DIR [--pairs N] [--seed S] [--no-gt] [--scale K]
(--scale K multiplies every image dimension by K, same road area)."""

import argparse
import os

import numpy as np
import yaml
from PIL import Image

FRONT_W, FRONT_H = 64, 64
BEV_ROWS, BEV_COLS = 64, 32
GRID = dict(x_min=3.0, x_max=19.0, y_min=-4.0, y_max=4.0, resolution=0.25)
ROAD = dict(height=1.5, pitch=-0.2, roll=0.0)
CAMERA = dict(fx=32.0, fy=32.0, cx=31.5, cy=31.5)


def configure(scale=1):
    """Sets the image sizes to `scale` times the default 64x64 / 64x32."""
    global FRONT_W, FRONT_H, BEV_ROWS, BEV_COLS  # pylint: disable=global-statement
    FRONT_W, FRONT_H, BEV_ROWS, BEV_COLS = 64 * scale, 64 * scale, 64 * scale, 32 * scale
    GRID["resolution"] = 0.25 / scale
    f, c = 32.0 * scale, (64 * scale - 1) / 2.0
    CAMERA.update(fx=f, fy=f, cx=c, cy=c)


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def front_from_bev():
    """Homography BEV pixel (col, row, 1) -> front pixel (u, v, 1)."""
    k = np.array([[CAMERA["fx"], 0, CAMERA["cx"]], [0, CAMERA["fy"], CAMERA["cy"]], [0, 0, 1]])
    r = rot_y(ROAD["pitch"]) @ rot_x(ROAD["roll"])  # road_from_vehicle rotation
    optical_from_vehicle = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)
    # road (x, y, 0) -> vehicle: R^T ((x, y, 0) - (0, 0, -h)) = R^T diag(1, 1, h) (x, y, 1)
    front_from_road = k @ optical_from_vehicle @ r.T @ np.diag([1.0, 1.0, ROAD["height"]])
    g = GRID
    road_from_bev = np.array([[0, -g["resolution"], g["x_max"] - 0.5 * g["resolution"]],
                              [g["resolution"], 0, g["y_min"] + 0.5 * g["resolution"]],
                              [0, 0, 1]])
    return front_from_road @ road_from_bev


def road_texture(x, y, rng_phase):
    """BGR colour of the road at (x, y) and a paint mask."""
    base = 90 + 20 * np.sin(1.7 * x + rng_phase) * np.cos(2.3 * y) + 10 * np.sin(5.1 * x * y)
    paint = (np.abs(np.abs(y) - 1.75) < 0.15) | ((np.abs(y) < 0.15) & (np.mod(x + rng_phase, 3.0) < 1.5))
    b = np.where(paint, 235, base)
    g = np.where(paint, 235, base + 5)
    r = np.where(paint, 230, base + 8)
    return np.stack([b, g, r], axis=-1), paint


def render_front(phase):
    h_inv = np.linalg.inv(front_from_bev())  # front -> BEV pixel
    v, u = np.mgrid[0:FRONT_H, 0:FRONT_W].astype(float)
    p = h_inv @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    col, row = p[0] / p[2], p[1] / p[2]
    g = GRID
    x = g["x_max"] - (row + 0.5) * g["resolution"]
    y = g["y_min"] + (col + 0.5) * g["resolution"]
    ground = (p[2] > 0) & (x > 0.5) & (x < 60)
    colour, _ = road_texture(x, y, phase)
    sky = np.array([230.0, 190.0, 150.0])
    img = np.where(ground[:, None], colour, sky)
    return img.reshape(FRONT_H, FRONT_W, 3)


def render_bev(phase):
    r, c = np.mgrid[0:BEV_ROWS, 0:BEV_COLS].astype(float)
    g = GRID
    x = g["x_max"] - (r + 0.5) * g["resolution"]
    y = g["y_min"] + (c + 0.5) * g["resolution"]
    return road_texture(x, y, phase)


def warp_ipm(front):
    """Homography IPM: bilinear sample of the front image for every BEV pixel."""
    h = front_from_bev()
    r, c = np.mgrid[0:BEV_ROWS, 0:BEV_COLS].astype(float)
    p = h @ np.stack([c.ravel(), r.ravel(), np.ones(c.size)])
    u, v = p[0] / p[2], p[1] / p[2]
    valid = (u >= 0) & (u <= FRONT_W - 1) & (v >= 0) & (v <= FRONT_H - 1)
    u0 = np.clip(np.floor(u), 0, FRONT_W - 2).astype(int)
    v0 = np.clip(np.floor(v), 0, FRONT_H - 2).astype(int)
    fu, fv = np.clip(u - u0, 0, 1)[:, None], np.clip(v - v0, 0, 1)[:, None]
    out = ((1 - fu) * (1 - fv) * front[v0, u0] + fu * (1 - fv) * front[v0, u0 + 1] +
           (1 - fu) * fv * front[v0 + 1, u0] + fu * fv * front[v0 + 1, u0 + 1])
    out[~valid] = 0
    return out.reshape(BEV_ROWS, BEV_COLS, 3), valid.reshape(BEV_ROWS, BEV_COLS)


def save_bgr(path, bgr):
    rgb = np.clip(np.round(bgr[:, :, ::-1]), 0, 255).astype(np.uint8)
    Image.fromarray(rgb).save(path)


def save_gray(path, mask):
    Image.fromarray(np.where(mask, 255, 0).astype(np.uint8)).save(path)


def dataset_yaml():
    bev_from_front = np.linalg.inv(front_from_bev())
    bev_from_front /= bev_from_front[2, 2]
    return {
        "front_image": {"width": FRONT_W, "height": FRONT_H},
        "bev": dict(rows=BEV_ROWS, cols=BEV_COLS, **GRID),
        "bev_from_front": [float(v) for v in bev_from_front.flatten()],
        "road_plane": dict(ROAD),
        "camera": dict(CAMERA),
    }


def write(out, pairs=4, seed=0, gt=True, splits=("train", "test")):
    rng = np.random.default_rng(seed)
    for split in splits:
        subs = ["A", "B", "ipm", "mask"] + (["gt", "gtmark"] if gt else [])
        for s in subs:
            os.makedirs(os.path.join(out, f"{split}_{s}"), exist_ok=True)
        for i in range(pairs):
            phase = float(rng.uniform(0, 3))
            name = f"{i:06d}.png"
            front = render_front(phase)
            front += rng.normal(0, 3, front.shape)
            ipm, ipm_valid = warp_ipm(front)
            bev, paint = render_bev(phase)
            label_mask = np.ones((BEV_ROWS, BEV_COLS), bool)
            label_mask[:, :2] = False  # a strip the stitched label does not cover
            label = np.where(label_mask[:, :, None], bev * 0.95 + 6, 0)
            save_bgr(os.path.join(out, f"{split}_A", name), front)
            save_bgr(os.path.join(out, f"{split}_B", name), label)
            save_bgr(os.path.join(out, f"{split}_ipm", name), ipm)
            save_gray(os.path.join(out, f"{split}_mask", name), label_mask)
            if gt:
                save_bgr(os.path.join(out, f"{split}_gt", name), bev)
                save_gray(os.path.join(out, f"{split}_gtmark", name), paint)
    with open(os.path.join(out, "dataset.yaml"), "w", encoding="utf-8") as f:
        yaml.safe_dump(dataset_yaml(), f, sort_keys=False)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("out")
    p.add_argument("--pairs", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-gt", action="store_true")
    p.add_argument("--scale", type=int, default=1)
    a = p.parse_args()
    configure(a.scale)
    write(a.out, a.pairs, a.seed, not a.no_gt)


if __name__ == "__main__":
    main()
