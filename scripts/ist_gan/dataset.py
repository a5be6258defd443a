"""Reads the paired dataset that `bipm pairs` writes (layout: docs/generator.md)."""

import os

import numpy as np
import torch
import yaml
from PIL import Image


class DatasetSpec:
    """The parts of DATASET/dataset.yaml the generator needs, validated."""

    def __init__(self, root):
        path = os.path.join(root, "dataset.yaml")
        with open(path, "r", encoding="utf-8") as f:
            doc = yaml.safe_load(f)
        if not isinstance(doc, dict):
            raise ValueError(f"{path}: not a YAML mapping")
        try:
            self.front_w = int(doc["front_image"]["width"])
            self.front_h = int(doc["front_image"]["height"])
            self.bev_rows = int(doc["bev"]["rows"])
            self.bev_cols = int(doc["bev"]["cols"])
            h = [float(v) for v in doc["bev_from_front"]]
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{path}: missing or bad field ({e})") from e
        if len(h) != 9 or not all(np.isfinite(h)):
            raise ValueError(f"{path}: bev_from_front must be 9 finite numbers")
        for name, v in (("front_image.width", self.front_w), ("front_image.height", self.front_h),
                        ("bev.rows", self.bev_rows), ("bev.cols", self.bev_cols)):
            if not 1 <= v <= 16384:
                raise ValueError(f"{path}: {name} = {v} out of range")
        self.bev_from_front = np.array(h).reshape(3, 3)
        self.doc = doc
        self.path = path


def read_bgr(path, width, height):
    """PNG -> float tensor (3, H, W), BGR, [-1, 1]; checks the size."""
    with Image.open(path) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=np.float32)
    if rgb.shape[0] != height or rgb.shape[1] != width:
        raise ValueError(f"{path}: size {rgb.shape[1]}x{rgb.shape[0]}, expected {width}x{height}")
    bgr = rgb[:, :, ::-1].copy()
    return torch.from_numpy(bgr).permute(2, 0, 1) / 127.5 - 1.0


def read_mask(path, width, height):
    with Image.open(path) as im:
        m = np.asarray(im.convert("L"), dtype=np.float32)
    if m.shape != (height, width):
        raise ValueError(f"{path}: size {m.shape[1]}x{m.shape[0]}, expected {width}x{height}")
    return torch.from_numpy((m >= 128).astype(np.float32))[None]


class PairDataset(torch.utils.data.Dataset):
    """(front A, label B, mask) triples of one split, ids sorted."""

    def __init__(self, root, split="train"):
        self.spec = DatasetSpec(root)
        self.root, self.split = root, split
        a_dir = os.path.join(root, f"{split}_A")
        if not os.path.isdir(a_dir):
            raise ValueError(f"{a_dir}: missing")
        self.ids = sorted(os.path.splitext(n)[0] for n in os.listdir(a_dir) if n.endswith(".png"))
        if not self.ids:
            raise ValueError(f"{a_dir}: no PNG images")
        for i in self.ids:
            for sub in ("B", "mask"):
                p = os.path.join(root, f"{split}_{sub}", i + ".png")
                if not os.path.isfile(p):
                    raise ValueError(f"{p}: missing (pair {i})")

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, index):
        i, s = self.ids[index], self.spec
        a = read_bgr(os.path.join(self.root, f"{self.split}_A", i + ".png"), s.front_w, s.front_h)
        b = read_bgr(os.path.join(self.root, f"{self.split}_B", i + ".png"), s.bev_cols, s.bev_rows)
        m = read_mask(os.path.join(self.root, f"{self.split}_mask", i + ".png"), s.bev_cols, s.bev_rows)
        ipm_path = os.path.join(self.root, f"{self.split}_ipm", i + ".png")
        ipm = read_bgr(ipm_path, s.bev_cols, s.bev_rows) if os.path.isfile(ipm_path) else torch.zeros_like(b)
        return {"A": a, "B": b, "mask": m, "ipm": ipm, "id": i}
