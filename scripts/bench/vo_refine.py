#!/usr/bin/python3
"""Labels under visual-odometry error (issue 16): exact VO vs realistic / strong
VO (and VO glitches) with and without pose refinement, per distance band,
against the ground truth, with the plain IPM as the floor.

Built on label_quality.py (scenes, true calibration, scoring, plain IPM); the
scene of a seed is the same at every VO level, only vo/vo.csv differs. Rows:
  exact vo        bipm pairs --poses vo on exact VO (the reference)
  exact refined   bipm pairs --poses refined on exact VO (must lose nothing)
  L vo / refined  the same on VO error level L (mild: a fifth of realistic)
  plain IPM       frame i's own homography IPM
Deltas are against "exact vo" of the same labels. Refinement statistics come
from the manifests; times from the summary's seconds per step.
"""
import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import label_quality as lq  # noqa: E402
import lq_reference as ref  # noqa: E402

# VO error levels of the bench: synth `vo` groups.
LEVELS = {
    "exact": {"level": "exact"},
    "realistic": {"level": "realistic"},
    "strong": {"level": "strong"},
    # 5 % of the frames carry a 10 cm / 0.5 deg jump, on top of realistic VO.
    # A fifth of realistic: VO an alignment can barely improve on.
    "mild": {"level": "custom", "scale_drift": 0.001, "translation_noise": 0.0002,
             "rotation_noise": math.radians(0.002)},
    "glitch": {"level": "realistic", "glitch_probability": 0.05, "glitch_translation": 0.10,
               "glitch_rotation": math.radians(0.5)},
}


def render(a, seed, level, w, h):
    work = os.path.join(a.out, "work", "s%d_%dx%d_%s_ss%d" % (seed, w, h, level, a.supersample))
    trav = os.path.join(work, "trav")
    os.makedirs(work, exist_ok=True)
    opts, meta = lq.plan_scene(seed, "clean", w, h, a.label_seconds, "count")
    opts["camera"]["supersample"] = a.supersample
    opts["vo"] = dict(LEVELS[level])
    cfg = os.path.join(work, "synth_config.yaml")
    lq.write_yaml(cfg, opts)
    if not os.path.exists(os.path.join(trav, "synth.yaml")):
        shutil.rmtree(trav, ignore_errors=True)
        lq.run([a.bipm, "--threads", str(a.threads), "synth", "--config", cfg, "--out", trav])
    calib = os.path.join(work, "calib.yaml")
    lq.write_calibration(calib, trav, w, h)
    return work, trav, calib, meta


def label_frames(trav, labels):
    T = ref.Traversal(trav)
    grid = ref.Grid(lq.GRID["x_min"], lq.GRID["x_max"], lq.GRID["y_min"], lq.GRID["y_max"], lq.GRID["res"])
    eligible = [t for t in T.timestamps if ref.passes_far_edge(T, grid, t)]
    stride = max(1, int(math.ceil(len(eligible) / float(labels))))
    return T, grid, stride, [T.timestamps[k] for k in range(0, len(eligible), stride)]


def step_seconds(text):
    """{step: seconds} from the 'seconds per step' line of the pairs summary."""
    m = re.search(r"seconds per step \(all workers\):(.*)", text)
    if not m:
        return {}
    return {k.strip(): float(v) for k, v in re.findall(r"([a-z +]+?) ([0-9.]+);", m.group(1))}


def run_pairs(a, work, trav, calib, stride, poses):
    d = os.path.join(work, "runs", poses)
    shutil.rmtree(d, ignore_errors=True)
    cmd = [a.bipm, "--threads", str(a.threads), "pairs", trav, "--calib", calib, "--out", d, "--stride",
           str(stride), "--no-progress", "--no-provenance", "--poses", poses] + a.flags.split()
    p, dt = lq.run(cmd)
    return d, dt, step_seconds(p.stdout), " ".join(cmd)


def score_run(d, label_ts, gt_dir):
    man, gts = lq.read_manifest(d), lq.read_manifest(gt_dir)
    out = {}
    for ti in label_ts:
        r, g = man.get(ti), gts.get(ti)
        if r is None or g is None or r.get("status") != "ok":
            continue
        lab = lq.imread(os.path.join(d, "%s_B" % r["split"], r["id"] + ".png"))
        msk = lq.imread(os.path.join(d, "%s_mask" % r["split"], r["id"] + ".png"), lq.cv2.IMREAD_GRAYSCALE)
        gt = lq.imread(os.path.join(gt_dir, "%s_gt" % g["split"], g["id"] + ".png"))
        out[ti] = (lq.score(lab, msk > 0, gt), r)
    return out


def kept_vo(record):
    """Whether a manifest row's window kept VO (--refine-vo-gate): 1 in the CSV."""
    return str(record.get("refine_kept_vo")) in ("1", "true")


def refine_stats(scored):
    rows = [r for _, r in scored.values() if r.get("poses") == "refined"]
    if not rows:
        return None
    f = lambda k: [float(r[k]) for r in rows]  # noqa: E731
    views, falls = sum(int(r["refine_views"]) for r in rows), sum(int(r["refine_fallbacks"]) for r in rows)
    # Views between keyframes (--refine-align-spacing), placed by the chain; absent before.
    followed = sum(int(r.get("refine_followed") or 0) for r in rows)
    # Labels whose corrections were all insignificant (--refine-vo-gate): kept VO.
    kept = sum(1 for r in rows if kept_vo(r))
    return dict(views=views, followed=followed, fallbacks=falls, mean_shift=float(np.mean(f("refine_mean_shift"))),
                max_shift=max(f("refine_max_shift")), max_yaw=max(f("refine_max_yaw_deg")), kept_vo=kept,
                significance=f("refine_significance"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bipm", default=os.environ.get("BIPM", os.path.join(lq.REPO, "build", "apps", "bipm")))
    ap.add_argument("--seed-list", default="1,2")
    ap.add_argument("--resolutions", default="640x480,1280x960")
    ap.add_argument("--levels", default="realistic,strong,glitch", help="VO error levels besides exact")
    ap.add_argument("--labels", type=int, default=4)
    ap.add_argument("--label-seconds", type=float, default=2.0)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--supersample", type=int, default=2,
                    help="rays per pixel along each axis of the rendered images (synth's default 2; "
                    "1 is a point-sampling camera, whose aliasing biases a photometric alignment)")
    ap.add_argument("--flags", default="", help="extra bipm pairs flags for every run")
    ap.add_argument("--out", default=os.path.join(lq.REPO, "out", "vo_refine"))
    ap.add_argument("--keep", action="store_true", help="keep rendered traversals")
    ap.add_argument("--per-label", action="store_true",
                    help="also a table per label: its significance and the far bands of vo and refined")
    a = ap.parse_args()
    a.bipm = os.path.abspath(a.bipm)
    seeds = [int(s) for s in a.seed_list.split(",")]
    levels = a.levels.split(",")
    t0 = time.time()
    table = {}  # (res, row) -> list of (seed, ti, psnr list)
    stats, times, commands, per_label = {}, {}, [], []
    ipm = {}  # (res, seed, ti) -> plain IPM PSNR per band
    for res in a.resolutions.split(","):
        w, h = [int(x) for x in res.split("x")]
        for seed in seeds:
            work0, trav0, calib0, _ = render(a, seed, "exact", w, h)
            T, grid, stride, label_ts = label_frames(trav0, a.labels)
            base = {}
            for level in ["exact"] + levels:
                work, trav, calib, _ = (work0, trav0, calib0, None) if level == "exact" else render(a, seed, level, w, h)
                for poses in ("vo", "refined"):
                    d, dt, steps, cmd = run_pairs(a, work, trav, calib, stride, poses)
                    commands.append(cmd)
                    scored = score_run(d, label_ts, os.path.join(work0, "runs", "vo"))
                    row = "%s %s" % (level, poses)
                    lq.log("%s seed %d %s: %d labels, %.1f s" % (res, seed, row, len(scored), dt))
                    if level == "exact" and poses == "vo":
                        base = {ti: s["psnr"] for ti, (s, _) in scored.items()}
                    for ti, (s, _) in scored.items():
                        table.setdefault((res, row), []).append((seed, ti, s["psnr"], base.get(ti)))
                    if poses == "vo":
                        vo_psnr = {ti: s["psnr"] for ti, (s, _) in scored.items()}
                    else:
                        per_label += label_rows(res, seed, level, scored, vo_psnr, base)
                    st = refine_stats(scored)
                    if st:
                        acc = stats.setdefault((res, row), dict(views=0, followed=0, fallbacks=0, mean_shift=[], max_shift=0,
                                                                max_yaw=0, kept_vo=0, significance=[]))
                        acc["kept_vo"] += st["kept_vo"]
                        acc["significance"] += st["significance"]
                        acc["views"] += st["views"]
                        acc["fallbacks"] += st["fallbacks"]
                        acc["followed"] += st["followed"]
                        acc["mean_shift"].append(st["mean_shift"])
                        acc["max_shift"] = max(acc["max_shift"], st["max_shift"])
                        acc["max_yaw"] = max(acc["max_yaw"], st["max_yaw"])
                    tt = times.setdefault((res, row), dict(labels=0, refine=0.0, label=0.0))
                    tt["labels"] += len(scored)
                    tt["refine"] += steps.get("pose refine", 0.0)
                    tt["label"] += steps.get("label", 0.0)
            for ti in label_ts:
                if ti in base:
                    img, cov = ref.plain_ipm(T, grid, ti)
                    gt_dir = os.path.join(work0, "runs", "vo")
                    g = lq.read_manifest(gt_dir)[ti]
                    gt = lq.imread(os.path.join(gt_dir, "%s_gt" % g["split"], g["id"] + ".png"))
                    ipm_psnr = lq.score(img, cov, gt)["psnr"]
                    ipm[(res, seed, ti)] = ipm_psnr
                    table.setdefault((res, "plain IPM"), []).append((seed, ti, ipm_psnr, base[ti]))
            if not a.keep:
                shutil.rmtree(os.path.join(a.out, "work"), ignore_errors=True)
    print(report(a, table, stats, times, commands, ipm, time.time() - t0))
    if a.per_label:
        print(per_label_report(per_label))
    return 0


def label_rows(res, seed, level, scored, vo_psnr, base):
    """Per label of a refined run: its significance, whether it kept VO, and
    the two far bands of the vo and refined labels against exact VO."""
    rows = []
    for ti, (s, r) in scored.items():
        if ti not in base or ti not in vo_psnr:
            continue
        vo = [p - q for p, q in zip(vo_psnr[ti], base[ti])]
        refined = [p - q for p, q in zip(s["psnr"], base[ti])]
        rows.append((res, seed, level, ti, float(r.get("refine_significance") or 0),
                     kept_vo(r), vo, refined))
    return rows


def per_label_report(rows):
    bands = ["%d-%d m" % b for b in lq.BANDS]
    L = ["Per label, by significance; dB against exact VO of the same label (vo / refined):", "",
         "| res | seed | level | label | significance | kept VO | " + " | ".join(bands[-2:]) + " |",
         "|" + "---|" * 8]
    for res, seed, level, ti, sig, kept, vo, refined in sorted(rows, key=lambda r: (r[0], r[2], r[4])):
        cells = ["%+.2f / %+.2f" % (vo[b], refined[b]) for b in (len(bands) - 2, len(bands) - 1)]
        L.append("| %s | %d | %s | %d | %.0f | %s | %s |" % (res, seed, level, ti, sig, "yes" if kept else "",
                                                           " | ".join(cells)))
    return "\n".join(L) + "\n"


def below_ipm(res, entries, ipm):
    """Labels of a row below their own plain IPM in at least one band."""
    n = 0
    for seed, ti, psnr, _ in entries:
        ref_psnr = ipm.get((res, seed, ti))
        if ref_psnr is not None and any(p < q for p, q in zip(psnr, ref_psnr) if p == p and q == q):
            n += 1
    return n


def report(a, table, stats, times, commands, ipm, wall):
    commit = subprocess.run(["git", "-C", lq.REPO, "rev-parse", "--short", "HEAD"], stdout=subprocess.PIPE,
                            text=True).stdout.strip()
    bands = ["%d-%d m" % b for b in lq.BANDS]
    L = ["# VO error and pose refinement (commit %s, %.0f s)" % (commit, wall), "",
         "`scripts/bench/vo_refine.py %s`" % " ".join(sys.argv[1:]), "",
         "PSNR per band (dB, mean over labels), and in brackets the mean / worst difference "
         "to `exact vo` of the same labels; below IPM: labels below their own plain IPM in at "
         "least one band; labels kept VO and significance: per label the largest squared "
         "Mahalanobis distance of a view's smoothed correction from zero, VO kept at or below "
         "--refine-vo-gate.", "",
         "| res | row | labels | " + " | ".join(bands) + " | below IPM | aligned / followed / kept VO | mean / max shift (m) "
         "| max yaw (deg) | refine / label s per label | labels kept VO | significance min / max |",
         "|" + "---|" * (10 + len(bands))]
    for (res, row), entries in table.items():
        P = np.array([e[2] for e in entries], float)
        D = np.array([np.array(e[2], float) - np.array(e[3], float) for e in entries if e[3] is not None], float)
        cells = []
        for b in range(len(bands)):
            m = np.nanmean(P[:, b])
            if row in ("exact vo",) or D.size == 0:
                cells.append("%.2f" % m)
            else:
                cells.append("%.2f (%+.2f / %+.2f)" % (m, np.nanmean(D[:, b]), np.nanmin(D[:, b])))
        st = stats.get((res, row))
        tt = times.get((res, row))
        sc = ("%d / %d / %d" % (st["views"], st["followed"], st["fallbacks"]), "%.3f / %.3f" % (np.mean(st["mean_shift"]), st["max_shift"]),
              "%.3f" % st["max_yaw"], "%d" % st["kept_vo"],
              "%.0f / %.0f" % (min(st["significance"]), max(st["significance"]))) if st else ("", "", "", "", "")
        tm = ("%.3f / %.3f" % (tt["refine"] / tt["labels"], tt["label"] / tt["labels"])) if tt and tt["labels"] else ""
        below = "" if row == "plain IPM" else "%d" % below_ipm(res, entries, ipm)
        L.append("| %s | %s | %d | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            res, row, len(entries), " | ".join(cells), below, sc[0], sc[1], sc[2], tm, sc[3], sc[4]))
    L += ["", "Commands (first traversal):", "", "```"] + commands[:2] + ["```", ""]
    return "\n".join(L)


if __name__ == "__main__":
    sys.exit(main())
