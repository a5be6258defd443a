#!/usr/bin/env python3
"""Prints the near-band / far-band comparison of a `bipm eval` output:
PSNR against ground truth, marking recall and sharpness of the generator vs
the homography IPM (stitched label for reference), and the issue-18 target
(far band: generator above IPM in all three; near band: PSNR at most 1 dB
below the IPM).

Usage: eval_table.py EVAL_DIR [--markdown]
Reads EVAL_DIR/bands.csv (needs a dataset with <split>_gt/ and _gtmark/)."""

import argparse
import csv
import math
import os
import sys

METRICS = [("psnr", "PSNR vs GT (dB)", 2), ("marking_recall", "marking recall", 3),
           ("sharpness", "sharpness", 0)]
KINDS = [("ipm", "IPM"), ("generated", "generated"), ("label", "label")]


def read_bands(eval_dir):
    with open(os.path.join(eval_dir, "bands.csv"), encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{eval_dir}/bands.csv: no bands")
    return rows


def number(row, key):
    v = row.get(key, "")
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def comparison(eval_dir):
    """{"near"/"far": {"range": "a-b m", metric: {kind: value}}} and the target checks."""
    rows = read_bands(eval_dir)
    out = {}
    for name, row in (("near", rows[0]), ("far", rows[-1])):
        entry = {"range": f"{number(row, 'near_m'):.1f}-{number(row, 'far_m'):.1f} m"}
        for metric, _, _ in METRICS:
            entry[metric] = {kind: number(row, f"{kind}.{metric}") for kind, _ in KINDS}
        out[name] = entry
    far, near = out["far"], out["near"]
    checks = []
    for metric, label, _ in METRICS:
        d = far[metric]["generated"] - far[metric]["ipm"]
        checks.append((f"far band {label}: generated above IPM", d > 0, d))
    d = near["psnr"]["generated"] - near["psnr"]["ipm"]
    checks.append(("near band PSNR: generated at most 1 dB below IPM", d >= -1.0, d))
    return out, checks


def fmt(v, digits):
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}f}"


def format_table(eval_dir, markdown=False):
    out, checks = comparison(eval_dir)
    header = ["metric"]
    for band in ("near", "far"):
        header += [f"{band} {k}" for _, k in KINDS] + [f"{band} gen-IPM"]
    lines = []
    body = []
    for metric, label, digits in METRICS:
        cells = [label]
        for band in ("near", "far"):
            v = out[band][metric]
            cells += [fmt(v[k], digits) for k, _ in KINDS] + [fmt(v["generated"] - v["ipm"], digits)]
        body.append(cells)
    if markdown:
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "---|" * len(header))
        lines += ["| " + " | ".join(c) + " |" for c in body]
    else:
        widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]
        for r in [header] + body:
            lines.append("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))))
    lines.append("")
    lines.append(f"near band {out['near']['range']}, far band {out['far']['range']} (bipm eval bands.csv)")
    for text, ok, d in checks:
        lines.append(f"{'met   ' if ok else 'MISSED'} {text} (difference {fmt(d, 3)})")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("eval_dir")
    p.add_argument("--markdown", action="store_true")
    a = p.parse_args(argv)
    print(format_table(a.eval_dir, a.markdown))
    return 0


if __name__ == "__main__":
    sys.exit(main())
