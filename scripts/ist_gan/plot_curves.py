#!/usr/bin/env python3
"""Plots train.py's curves as plain SVG and writes one self-contained HTML page
with them, the near/far band table of a `bipm eval` run and sample pairs
(front | homography IPM | generated | stitched label | ground truth, the
paired images `bipm eval` writes).

Usage:
  plot_curves.py --run RUN_DIR [--eval EVAL_DIR] [--out DIR] [--samples 6] [--smooth 25]
Reads RUN_DIR/losses.csv and RUN_DIR/validation.csv (when present); writes
DIR/losses.svg, DIR/validation.svg and DIR/index.html (DIR defaults to
RUN_DIR/curves). No plotting library needed."""

import argparse
import base64
import csv
import html
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import eval_table  # noqa: E402

COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]


def read_csv(path):
    if not os.path.isfile(path):
        return []
    with open(path, encoding="utf-8") as f:
        return list(csv.DictReader(f))


def column(rows, key):
    out = []
    for r in rows:
        try:
            out.append(float(r[key]))
        except (KeyError, TypeError, ValueError):
            out.append(float("nan"))
    return out


def smooth(values, window):
    """Trailing moving average over the finite values of the last `window`."""
    out, acc = [], []
    for v in values:
        if math.isfinite(v):
            acc.append(v)
        acc = acc[-window:]
        out.append(sum(acc) / len(acc) if acc else float("nan"))
    return out


def nice_ticks(lo, hi, count=5):
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / count
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 5, 10) if m * mag >= raw), default=raw)
    first = math.ceil(lo / step) * step
    ticks = []
    t = first
    while t <= hi + 1e-9 * step:
        ticks.append(t)
        t += step
    return ticks


def tick_label(v):
    if v == 0:
        return "0"
    if abs(v) >= 1000 or abs(v) < 0.01:
        return f"{v:.3g}"
    return f"{v:.4g}"


def line_chart(title, series, x_label, width=560, height=300, markers=False):
    """series: list of (name, xs, ys). Returns an <svg> string."""
    left, right, top, bottom = 62, 150, 28, 40
    pw, ph = width - left - right, height - top - bottom
    pts = [(x, y) for _, xs, ys in series for x, y in zip(xs, ys) if math.isfinite(x) and math.isfinite(y)]
    e = html.escape
    s = [f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' "
         f"viewBox='0 0 {width} {height}' font-family='sans-serif' font-size='11'>",
         f"<rect width='{width}' height='{height}' fill='white'/>",
         f"<text x='{left}' y='16' font-size='13' font-weight='bold'>{e(title)}</text>"]
    if not pts:
        s.append(f"<text x='{left + 10}' y='{top + ph / 2}'>no data</text></svg>")
        return "".join(s)
    x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
    y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
    if x1 == x0:
        x0, x1 = x0 - 1, x1 + 1
    if y1 == y0:
        y0, y1 = y0 - 1, y1 + 1
    pad = 0.05 * (y1 - y0)
    y0, y1 = y0 - pad, y1 + pad

    def px(x):
        return left + (x - x0) / (x1 - x0) * pw

    def py(y):
        return top + (1 - (y - y0) / (y1 - y0)) * ph

    s.append(f"<rect x='{left}' y='{top}' width='{pw}' height='{ph}' fill='none' stroke='#888'/>")
    for t in nice_ticks(y0, y1):
        s.append(f"<line x1='{left}' x2='{left + pw}' y1='{py(t):.1f}' y2='{py(t):.1f}' stroke='#eee'/>"
                 f"<text x='{left - 4}' y='{py(t) + 4:.1f}' text-anchor='end'>{tick_label(t)}</text>")
    for t in nice_ticks(x0, x1):
        s.append(f"<text x='{px(t):.1f}' y='{top + ph + 14}' text-anchor='middle'>{tick_label(t)}</text>")
    s.append(f"<text x='{left + pw / 2}' y='{height - 6}' text-anchor='middle'>{e(x_label)}</text>")
    for k, (name, xs, ys) in enumerate(series):
        colour = COLOURS[k % len(COLOURS)]
        segments, cur = [], []
        for x, y in zip(xs, ys):
            if math.isfinite(x) and math.isfinite(y):
                cur.append(f"{px(x):.1f},{py(y):.1f}")
            elif cur:
                segments.append(cur)
                cur = []
        if cur:
            segments.append(cur)
        for seg in segments:
            s.append(f"<polyline fill='none' stroke='{colour}' stroke-width='1.5' points='{' '.join(seg)}'/>")
            if markers:
                for p in seg:
                    cx, cy = p.split(",")
                    s.append(f"<circle cx='{cx}' cy='{cy}' r='2.5' fill='{colour}'/>")
        ly = top + 12 + 16 * k
        s.append(f"<line x1='{left + pw + 10}' x2='{left + pw + 28}' y1='{ly - 4}' y2='{ly - 4}' "
                 f"stroke='{colour}' stroke-width='2'/><text x='{left + pw + 32}' y='{ly}'>{e(name)}</text>")
    s.append("</svg>")
    return "".join(s)


def loss_chart(rows, window):
    it = column(rows, "iteration")
    keys = [k for k in ("G_total", "G_GAN", "G_FM", "G_VGG", "G_L1", "G_GRAD", "D_real", "D_fake")
            if rows and k in rows[0] and any(v != 0 for v in column(rows, k) if math.isfinite(v))]
    series = [(k, it, smooth(column(rows, k), window)) for k in keys]
    return line_chart(f"Training losses (moving average of {window} iterations)", series, "iteration")


def validation_charts(rows):
    if not rows:
        return []
    it = column(rows, "iteration")
    ref = rows[0].get("reference", "gt")
    split = rows[0].get("split", "")
    charts = [line_chart(f"Validation PSNR vs {ref} (dB, {split} split)",
                         [("generated", it, column(rows, "generated_psnr")),
                          ("IPM", it, column(rows, "ipm_psnr"))], "iteration", markers=True)]
    if any(math.isfinite(v) for v in column(rows, "generated_marking_recall")):
        charts.append(line_chart(f"Validation marking recall ({split} split)",
                                 [("generated", it, column(rows, "generated_marking_recall")),
                                  ("IPM", it, column(rows, "ipm_marking_recall"))], "iteration",
                                 markers=True))
    return charts


def sample_images(eval_dir, count):
    pairs = os.path.join(eval_dir, "pairs")
    if not os.path.isdir(pairs):
        return []
    names = sorted(n for n in os.listdir(pairs) if n.endswith(".png"))
    if len(names) > count:  # spread over the split
        names = [names[round(i * (len(names) - 1) / max(1, count - 1))] for i in range(count)]
    out = []
    for n in names:
        with open(os.path.join(pairs, n), "rb") as f:
            out.append((n[:-4], base64.b64encode(f.read()).decode("ascii")))
    return out


def write(run_dir, out_dir, eval_dir=None, samples=6, window=25):
    os.makedirs(out_dir, exist_ok=True)
    losses = read_csv(os.path.join(run_dir, "losses.csv"))
    val = read_csv(os.path.join(run_dir, "validation.csv"))
    loss_svg = loss_chart(losses, window)
    val_svgs = validation_charts(val)
    with open(os.path.join(out_dir, "losses.svg"), "w", encoding="utf-8") as f:
        f.write(loss_svg)
    if val_svgs:
        with open(os.path.join(out_dir, "validation.svg"), "w", encoding="utf-8") as f:
            f.write(val_svgs[0])
        if len(val_svgs) > 1:
            with open(os.path.join(out_dir, "validation_recall.svg"), "w", encoding="utf-8") as f:
                f.write(val_svgs[1])
    e = html.escape
    h = ["<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>IST GAN training</title><style>"
         "body{font-family:sans-serif;margin:20px}pre{background:#f4f4f4;padding:8px}"
         ".pair img{image-rendering:pixelated;height:192px}.charts svg{margin:4px}</style></head><body>",
         f"<h1>IST GAN training: {e(os.path.abspath(run_dir))}</h1>",
         f"<p>{len(losses)} iterations logged, {len(val)} validations.</p>",
         "<div class='charts'>", loss_svg] + val_svgs + ["</div>"]
    if eval_dir and os.path.isfile(os.path.join(eval_dir, "bands.csv")):
        h.append(f"<h2>bipm eval ({e(os.path.abspath(eval_dir))})</h2>")
        try:
            h.append(f"<pre>{e(eval_table.format_table(eval_dir))}</pre>")
        except (ValueError, KeyError) as err:
            h.append(f"<p>no band table: {e(str(err))}</p>")
        report = os.path.join(eval_dir, "report.html")
        if os.path.isfile(report):
            h.append(f"<p>Full report: <a href='file://{e(os.path.abspath(report))}'>report.html</a></p>")
    if eval_dir:
        imgs = sample_images(eval_dir, samples)
        if imgs:
            h.append("<h2>Samples</h2><p>front | homography IPM | generated | stitched label | ground truth</p>")
            for name, data in imgs:
                h.append(f"<div class='pair'><div>{e(name)}</div><img alt='{e(name)}' "
                         f"src='data:image/png;base64,{data}'></div>")
    h.append("</body></html>\n")
    page = os.path.join(out_dir, "index.html")
    with open(page, "w", encoding="utf-8") as f:
        f.write("\n".join(h))
    return page


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="train.py --out directory")
    p.add_argument("--eval", help="bipm eval --out directory (band table and sample pairs)")
    p.add_argument("--out", help="output directory (default RUN/curves)")
    p.add_argument("--samples", type=int, default=6)
    p.add_argument("--smooth", type=int, default=25, help="moving-average window of the loss curves")
    a = p.parse_args(argv)
    page = write(a.run, a.out or os.path.join(a.run, "curves"), a.eval, a.samples, max(1, a.smooth))
    print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
