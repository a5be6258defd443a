#!/usr/bin/python3
"""Per-traversal scores of a kept label_quality.sh run (--keep).

    scripts/bench/lq_per_seed.py OUT [RUN ...]

For every traversal under OUT/work/, each RUN (a directory name under
runs/, default bipm_pairs_robust and bipm_pairs_latest) is scored against
the default run's ground truth with label_quality.py's own score(), on the
labels the report scored: mean PSNR per distance band, and the object cells
summed over the labels (the report sums these over the seeds).
"""
import glob
import os
import sys

import cv2
import numpy as np
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import label_quality as lq  # noqa: E402


def score_run(work, name, labels):
    ref = os.path.join(work, "runs", "bipm_pairs_default")
    run = os.path.join(work, "runs", name)
    truth, rows = lq.read_manifest(ref), lq.read_manifest(run)
    psnr, objects = [], 0
    # The report's labels: the first `labels` frames of the stride.
    for ti in sorted(truth)[:labels]:
        row = truth[ti]
        r = rows.get(ti)
        if r is None or r.get("status") != "ok":
            continue
        gt = lq.imread(os.path.join(ref, "%s_gt" % row["split"], row["id"] + ".png"))
        free = lq.imread(os.path.join(ref, "%s_gtfree" % row["split"], row["id"] + ".png"),
                         cv2.IMREAD_GRAYSCALE)
        label = lq.imread(os.path.join(run, "%s_B" % r["split"], r["id"] + ".png"))
        mask = lq.imread(os.path.join(run, "%s_mask" % r["split"], r["id"] + ".png"), cv2.IMREAD_GRAYSCALE)
        s = lq.score(label, mask > 0, gt, free)
        psnr.append(s["psnr"])
        objects += s.get("obj_cells", 0)
    return (np.mean(psnr, axis=0) if psnr else [float("nan")] * len(lq.BANDS)), objects


def main():
    out = sys.argv[1]
    names = sys.argv[2:] or ["bipm_pairs_robust", "bipm_pairs_latest"]
    with open(os.path.join(out, "label_quality.yaml")) as f:
        kept = yaml.safe_load(f)
    traversals = kept["traversals"]
    lq.set_far_edge(kept.get("far_edge", 36.0))
    bands = " | ".join("%g-%g m" % b for b in lq.BANDS)
    print("| traversal | run | %s | object cells |" % bands)
    print("|---|---|%s---|" % ("---|" * len(lq.BANDS)))
    for work in sorted(glob.glob(os.path.join(out, "work", "*"))):
        t = traversals.get(os.path.basename(work))
        if t is None:
            continue
        for name in names:
            p, o = score_run(work, name, t["labels"])
            print("| %s | %s | %s | %d |" % (os.path.basename(work), name,
                                            " | ".join("%.2f" % v for v in p), o))


if __name__ == "__main__":
    main()
