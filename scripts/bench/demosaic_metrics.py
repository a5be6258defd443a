#!/usr/bin/python3
"""Tables of scripts/bench/demosaic.sh: PSNR of every demosaicing method
against the synthetic ground truth, computed here with numpy and OpenCV's PNG
reader only (independently of lib/).

(a) front: bipm demosaic output vs gt/rgb/<ts>.png (noise-free, pre-mosaic),
    all three channels, 4-pixel border excluded; time per frame from
    demosaic.txt (one thread).
(b) IPM: bipm ipm output vs bipm synth-gt (true albedo BEV) on the IPM's
    mask, one global gain per image (least squares over its valid cells),
    by bands of BEV rows from near to far.
(c) labels: bipm pairs <split>_B vs <split>_gt on <split>_mask, one global
    gain per label over its covered cells.
Every PSNR pools the squared errors of all images (and seeds) first.
"""
import argparse
import glob
import math
import os
import re

import cv2
import numpy as np

BANDS = [(4.0, 10.4), (10.4, 16.8), (16.8, 23.2), (23.2, 29.6)]  # metres ahead
X_MAX, RES = 29.6, 0.05


class Pool:
    def __init__(self):
        self.sq = 0.0
        self.n = 0

    def add(self, err, mask=None):
        err = err.astype(np.float64)
        if mask is not None:
            err = err[mask]
        self.sq += float(np.sum(err * err))
        self.n += err.size

    def psnr(self):
        if self.n == 0:
            return float("nan")
        return 10 * math.log10(255.0**2 / (self.sq / self.n))


def read(path, flags=cv2.IMREAD_UNCHANGED):
    image = cv2.imread(path, flags)
    if image is None:
        raise SystemExit(f"cannot read {path}")
    return image


def gain_fit(image, truth, mask):
    a = image[mask].astype(np.float64)
    b = truth[mask].astype(np.float64)
    return float(np.sum(a * b) / max(np.sum(a * a), 1e-9))


def front(run, traversal, front_pool):
    for path in sorted(glob.glob(os.path.join(run, "front", "*.png"))):
        truth = read(os.path.join(traversal, "gt", "rgb", os.path.basename(path)))
        image = read(path)
        b = 4
        front_pool.add(image[b:-b, b:-b].astype(np.float64) - truth[b:-b, b:-b])


def ipm(run, gt_dir, pools):
    for path in sorted(glob.glob(os.path.join(run, "ipm", "ipm", "*.png"))):
        name = os.path.basename(path)
        truth = read(os.path.join(gt_dir, name)).astype(np.float64)
        image = read(path).astype(np.float64)
        valid = read(os.path.join(run, "ipm", "mask", name), cv2.IMREAD_GRAYSCALE) > 0
        g = gain_fit(image, truth, valid)
        err = g * image - truth
        rows = np.arange(image.shape[0])
        x = X_MAX - (rows + 0.5) * RES
        for k, (near, far) in enumerate(BANDS):
            band = np.zeros_like(valid)
            band[(x >= near) & (x < far), :] = True
            pools[k].add(err, band & valid)


def labels(run, pools):
    for gt_dir in sorted(glob.glob(os.path.join(run, "pairs", "*_gt"))):
        split = gt_dir[: -len("_gt")]
        for path in sorted(glob.glob(os.path.join(gt_dir, "*.png"))):
            name = os.path.basename(path)
            label_path = os.path.join(split + "_B", name)
            if not os.path.exists(label_path):
                continue
            truth = read(path).astype(np.float64)
            label = read(label_path).astype(np.float64)
            covered = read(os.path.join(split + "_mask", name), cv2.IMREAD_GRAYSCALE) == 255
            if covered.sum() < 100:
                continue
            err = gain_fit(label, truth, covered) * label - truth
            half = label.shape[0] // 2
            far = np.zeros_like(covered)
            far[:half] = True
            pools["all"].add(err, covered)
            pools["far"].add(err, covered & far)
            pools["near"].add(err, covered & ~far)
            pools["count"] += 1


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("root")
    parser.add_argument("--methods", nargs="+", required=True)
    parser.add_argument("--sizes", nargs="+", required=True)
    args = parser.parse_args()
    for size in args.sizes:
        seeds = sorted(glob.glob(os.path.join(args.root, f"{size}_seed*")))
        print(f"\n### {size}, seeds {', '.join(s.rsplit('seed', 1)[1] for s in seeds)}\n")
        rows = []
        for m in args.methods:
            fp = Pool()
            bands = [Pool() for _ in BANDS]
            lp = {"all": Pool(), "far": Pool(), "near": Pool(), "count": 0}
            ms, decode, frames = [], [], 0
            for seed_dir in seeds:
                run = os.path.join(seed_dir, m)
                traversal = os.path.join(seed_dir, "traversal")
                front(run, traversal, fp)
                ipm(run, os.path.join(seed_dir, "gt_bev"), bands)
                labels(run, lp)
                text = open(os.path.join(run, "demosaic.txt")).read()
                hit = re.search(r"(\d+) frames .*decode ([\d.]+) ms, demosaic ([\d.]+) ms", text)
                frames += int(hit.group(1))
                decode.append(float(hit.group(2)))
                ms.append(float(hit.group(3)))
            rows.append((m, fp, bands, lp, np.median(ms), np.median(decode), frames))
        print("(a) front image vs noise-free truth, and time per frame (one thread, median of seeds)\n")
        print("| method | PSNR dB | frames | demosaic ms | decode ms |")
        print("|---|---:|---:|---:|---:|")
        for m, fp, _, _, ms, dec, frames in rows:
            print(f"| {m} | {fp.psnr():.2f} | {frames} | {ms:.1f} | {dec:.1f} |")
        print("\n(b) bipm ipm vs true BEV, PSNR dB after one gain per image, by distance ahead\n")
        print("| method | " + " | ".join(f"{a:g}-{b:g} m" for a, b in BANDS) + " |")
        print("|---|" + "---:|" * len(BANDS))
        for m, _, bands, _, _, _, _ in rows:
            print(f"| {m} | " + " | ".join(f"{p.psnr():.2f}" for p in bands) + " |")
        print("\n(c) bipm pairs label vs <split>_gt on the coverage mask, one gain per label\n")
        print("| method | labels | all dB | far half dB | near half dB |")
        print("|---|---:|---:|---:|---:|")
        for m, _, _, lp, _, _, _ in rows:
            print(f"| {m} | {lp['count']} | {lp['all'].psnr():.2f} | {lp['far'].psnr():.2f} | "
                  f"{lp['near'].psnr():.2f} |")


if __name__ == "__main__":
    main()
