#!/usr/bin/python3
"""Label-quality benchmark (issue 15 item 5); entry point scripts/bench/label_quality.sh.

Renders random synthetic traversals (bipm synth --config), runs bipm pairs
(default, every policy, unlimited window) and bipm ipm on them with the TRUE
calibration, builds plain independent references (lq_reference.py: homography
IPM and a latest-overwrite stitcher, no bipm code), and scores everything
against the ground truth per distance band.
"""
import argparse
import csv
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lq_reference as ref  # noqa: E402

REPO = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
BANDS = [(4, 12), (12, 20), (20, 28), (28, 36)]
GRID = dict(x_min=4.0, x_max=36.0, y_min=-8.0, y_max=8.0, res=0.05)


def set_far_edge(x_max):
    """Grid far edge x_max (m): four equal bands of rows from 4 m to it."""
    GRID["x_max"] = float(x_max)
    step = (x_max - GRID["x_min"]) / 4.0
    BANDS[:] = [(GRID["x_min"] + k * step, GRID["x_min"] + (k + 1) * step) for k in range(4)]
FPS = 16.0


def log(*a):
    print("[lq %s]" % time.strftime("%H:%M:%S"), *a, file=sys.stderr, flush=True)


def run(cmd, check=True, quiet=True, timeout=None):
    t0 = time.time()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
    dt = time.time() - t0
    if check and p.returncode != 0:
        raise RuntimeError("command failed (rc %d): %s\n%s" % (p.returncode, " ".join(cmd), p.stdout[-3000:]))
    return p, dt


# ---------------------------------------------------------------- scenes


def drive_s(d, T, t):
    """Replica of the synth drive profile (lib/synth/scene.cc DriveS), for planning only."""
    tb = d["brake_start_fraction"] * T
    ts = tb + d["brake_fraction"] * T
    tg = ts + d["stop_fraction"] * T
    tc = tg + d["accelerate_fraction"] * T
    vs, ve = d["speed_start"], d["speed_end"]
    sb = vs * tb
    sst = sb + vs * (ts - tb) / 2
    scr = sst + ve * (tc - tg) / 2
    if t < tb:
        return vs * t
    if t < ts:
        ln = ts - tb
        u = (t - tb) / ln
        return sb + vs * ln * 0.5 * (u + math.sin(math.pi * u) / math.pi)
    if t < tg:
        return sst
    if t < tc:
        ln = tc - tg
        u = (t - tg) / ln
        return sst + ve * ln * 0.5 * (u - math.sin(math.pi * u) / math.pi)
    return scr + ve * (t - tc)


def plan_scene(seed, variant, width, height, label_seconds, traffic_key):
    """Synth options (dict of groups) for one seed/variant/resolution.
    Road, speeds and exposure come from the seed alone, so the three variants
    and two resolutions of a seed share the scene."""
    rng = np.random.default_rng(1000 + seed)
    road = dict(start_heading=float(rng.uniform(-math.pi, math.pi)),
                curve_radius=float(rng.uniform(30, 200)),
                lane_width=float(rng.uniform(2.8, 4.2)),
                asphalt_albedo=float(rng.uniform(0.18, 0.45)),
                texture_contrast=float(rng.uniform(0.2, 0.6)))
    vs = float(rng.uniform(3, 15))
    ve = float(rng.uniform(3, 15))
    exposure = float(rng.uniform(0.75, 1.3))
    stop_s = float(rng.uniform(3, 5))
    jitter = float(rng.uniform(0.10, 0.14))
    tail_m = GRID["x_max"] + 8.0  # > far edge + margin
    if variant == "clean":
        # cruise at speed_start; the (mandatory) brake of the drive story is
        # squeezed into the last 2 % of the drive, after every evaluated label.
        n = int(math.ceil((label_seconds + tail_m / vs) * FPS * 1.04)) + 4
        while True:
            T = n / FPS
            d = dict(frames=n, speed_start=vs, speed_end=ve, brake_start_fraction=0.97,
                     brake_fraction=0.01, stop_fraction=0.0, accelerate_fraction=0.01,
                     lane_change_start_fraction=min(0.9, 0.5 * label_seconds / T), lane_change_seconds=3.0)
            if drive_s(d, T, T) - drive_s(d, T, label_seconds) >= tail_m - 2:
                break
            n = int(n * 1.08) + 1
    else:
        # cruise, brake, stand still stop_s seconds, accelerate, cruise: labels
        # before, during and after the standstill.
        c1, b, a = 0.6 * label_seconds, 1.5, 1.5
        post_labels = 0.4 * label_seconds
        c2 = max(1.0, (tail_m - ve * a / 2) / ve + post_labels)
        T = c1 + b + stop_s + a + c2
        n = int(math.ceil(T * FPS))
        T = n / FPS
        lc0 = (c1 + b + stop_s + a + 0.1) / T
        d = dict(frames=n, speed_start=vs, speed_end=ve, brake_start_fraction=c1 / T,
                 brake_fraction=b / T, stop_fraction=stop_s / T, accelerate_fraction=a / T,
                 lane_change_start_fraction=min(lc0, 0.99), lane_change_seconds=3.0)
    opts = {
        "preset": "demo",
        "seed": seed,
        "camera": dict(width=width, height=height, frame_rate_hz=FPS, fx=0, fy=0, cx=0, cy=0),
        "drive": d,
        "road": road,
        "objects": {},
        # exact VO: this bench measures fusion, exposure and traffic; pose
        # error and its refinement are vo_refine.py's (the demo preset's own
        # default is realistic VO)
        "vo": {"level": "exact"},
        # a finer orthophoto only sharpens the independent GT check (gt_from_orthophoto)
        "gt": dict(orthophoto_resolution=0.05),
        # a global exposure: the sudden-change gain from frame 0 with an
        # auto-exposure so slow (1e4 frames) that it stays (drift < 2 %).
        "lighting": dict(sudden_change_fraction=0.0, sudden_change_gain=exposure,
                         adaptation_frames=10000.0,
                         exposure_jitter=jitter if variant == "jitter" else 0.0),
    }
    if variant == "traffic":
        if traffic_key == "traffic":
            # random traffic from the seed; count is the expected number
            opts["objects"]["traffic"] = "random"
            opts["objects"]["count"] = 12
        else:
            opts["objects"]["count"] = 8
    else:
        opts["objects"]["count"] = 0
    meta = dict(speed_start=vs, speed_end=ve, exposure=exposure, jitter=opts["lighting"]["exposure_jitter"],
                standstill_s=(stop_s if variant != "clean" else 0.0), frames=n, **road)
    return opts, meta


def write_yaml(path, data):
    with open(path, "w") as f:
        yaml.safe_dump(data, f, default_flow_style=False, sort_keys=False)


def detect_traffic(bipm, tmp):
    """Does `bipm synth` accept objects.traffic: random?"""
    os.makedirs(tmp, exist_ok=True)
    cfg = os.path.join(tmp, "probe.yaml")
    write_yaml(cfg, {"preset": "test", "camera": {"width": 64, "height": 48, "supersample": 1},
                     "drive": {"frames": 4}, "objects": {"traffic": "random"}})
    p, _ = run([bipm, "synth", "--config", cfg, "--out", os.path.join(tmp, "probe_trav")], check=False)
    shutil.rmtree(os.path.join(tmp, "probe_trav"), ignore_errors=True)
    if p.returncode != 0:
        # make sure the probe itself is fine without the key
        write_yaml(cfg, {"preset": "test", "camera": {"width": 64, "height": 48, "supersample": 1},
                         "drive": {"frames": 4}, "objects": {"count": 1}})
        p0, _ = run([bipm, "synth", "--config", cfg, "--out", os.path.join(tmp, "probe_trav")], check=False)
        shutil.rmtree(os.path.join(tmp, "probe_trav"), ignore_errors=True)
        if p0.returncode != 0:
            log("WARNING: the traffic probe fails without objects.traffic too:", p0.stdout[-300:])
    return ("traffic" if p.returncode == 0 else "count"), p.stdout.strip().splitlines()[-1:] if p.stdout else []


def detect_policies(bipm):
    p, _ = run([bipm, "pairs", "--help"], check=False)
    text = p.stdout
    line = ""
    for ln in text.splitlines():
        if "--policy" in ln:
            line = ln
            break
    seg = line.split("--policy", 1)[-1]
    # words adjacent to '|'
    words = re.findall(r"([A-Za-z_-]+)\s*(?:\([^)]*\))?\s*\|", seg) + re.findall(r"\|\s*([A-Za-z_-]+)", seg)
    out = []
    for w in words:
        if w not in out:
            out.append(w)
    return out or ["latest", "best", "robust"]


def write_calibration(path, trav, width, height):
    cam = ref.Camera(trav)
    with open(os.path.join(trav, "gt", "road_plane.yaml")) as f:
        rp = yaml.safe_load(f)
    bonnet = os.path.join(trav, "gt", "bonnet_mask.png")
    png = ""
    if os.path.exists(bonnet):
        m = cv2.imread(bonnet, cv2.IMREAD_GRAYSCALE)
        if m is not None and m.any():
            png = os.path.abspath(bonnet)
    calib = {
        "camera": {
            "dir": "stereo/centre", "width": width, "height": height, "bayer": "GBRG",
            "model": {"kind": "sdk", "sdk_name": "stereo_narrow_left", "models_dir": "", "opencv_yaml": "",
                      "intrinsics": [cam.fx, cam.fy, cam.cx, cam.cy]},
            "vehicle_from_camera": [0.0] * 6,
        },
        "road_plane": {"height": float(rp["height"]), "pitch": float(rp["pitch"]), "roll": float(rp["roll"])},
        "bev": {"x_min": GRID["x_min"], "x_max": GRID["x_max"], "y_min": GRID["y_min"], "y_max": GRID["y_max"],
                "resolution": GRID["res"], "multiple_of": 16},
        "ego_mask": {"bonnet_row": -1, "polygon": [], "png": png},
    }
    with open(path, "w") as f:
        f.write("# TRUE calibration of a label-quality benchmark traversal (gt/road_plane.yaml,\n"
                "# gt/bonnet_mask.png); grid %g-%g m x +-8 m at 0.05 m.\n" % (GRID["x_min"], GRID["x_max"]))
        yaml.safe_dump(calib, f, default_flow_style=None, sort_keys=False)


# ---------------------------------------------------------------- metrics


def band_rows(x_lo, x_hi, rows):
    r = np.arange(rows)
    x = GRID["x_max"] - (r + 0.5) * GRID["res"]
    return (x >= x_lo) & (x < x_hi)


def score(img, cov, gt, gtfree=None):
    """Per band PSNR after one global least-squares gain, coverage; object cells."""
    m = img.astype(np.float64)
    g = gt.astype(np.float64)
    cov = cov.astype(bool)
    out = {"psnr": [], "cov": [], "gain": float("nan"), "coverage": float(cov.mean())}
    if cov.sum() < 10:
        out["psnr"] = [float("nan")] * len(BANDS)
        out["cov"] = [0.0] * len(BANDS)
        return out
    mm = m[cov]
    gg = g[cov]
    den = float((mm * mm).sum())
    gain = float((mm * gg).sum() / den) if den > 0 else 1.0
    out["gain"] = gain
    err2 = ((gain * m - g) ** 2).mean(axis=2)
    rows = img.shape[0]
    for lo, hi in BANDS:
        br = band_rows(lo, hi, rows)
        c = cov[br]
        out["cov"].append(float(c.mean()))
        if c.sum() < 10:
            out["psnr"].append(float("nan"))
            continue
        mse = float(err2[br][c].mean())
        out["psnr"].append(10 * math.log10(255.0 ** 2 / max(mse, 1e-10)))
    if gtfree is not None:
        elig = cov & (gtfree >= 128)
        diff = np.abs(gain * m - g).mean(axis=2)
        obj = elig & (diff > 40) & (gtfree < 255)
        out["obj_cells"] = int(obj.sum())
        out["obj_elig"] = int(elig.sum())
    return out


def read_manifest(d):
    p = os.path.join(d, "manifest.csv")
    rows = {}
    if not os.path.exists(p):
        return rows
    with open(p) as f:
        for r in csv.DictReader(f):
            rows[int(r["timestamp"])] = r
    return rows


def imread(p, flags=cv2.IMREAD_COLOR):
    if not os.path.exists(p):
        return None
    return cv2.imread(p, flags)


# ---------------------------------------------------------------- one traversal


def bench_traversal(a, bipm, name, seed, variant, width, height, policies, traffic_key, window_ok, report):
    work = os.path.join(a.out, "work", name)
    trav = os.path.join(work, "trav")
    os.makedirs(work, exist_ok=True)
    times = {}
    opts, meta = plan_scene(seed, variant, width, height, a.label_seconds, traffic_key)
    opts["camera"]["supersample"] = a.supersample
    cfg = os.path.join(work, "synth_config.yaml")
    write_yaml(cfg, opts)
    if not os.path.exists(os.path.join(trav, "synth.yaml")):
        shutil.rmtree(trav, ignore_errors=True)
        _, times["synth"] = run([bipm, "--threads", str(a.threads), "synth", "--config", cfg, "--out", trav])
    else:
        times["synth"] = 0.0
    calib = os.path.join(work, "calib.yaml")
    write_calibration(calib, trav, width, height)

    T = ref.Traversal(trav)
    grid = ref.Grid(GRID["x_min"], GRID["x_max"], GRID["y_min"], GRID["y_max"], GRID["res"])
    eligible = [t for t in T.timestamps if ref.passes_far_edge(T, grid, t)]
    n_e = len(eligible)
    stride = max(1, int(math.ceil(n_e / float(a.labels))))
    label_ts = [T.timestamps[k] for k in range(0, n_e, stride)]
    log("%s: %d frames, %d eligible label frames, stride %d -> %d labels (v %.1f/%.1f m/s, standstill %.1f s)"
        % (name, len(T.timestamps), n_e, stride, len(label_ts), meta["speed_start"], meta["speed_end"],
           meta["standstill_s"]))

    # bipm runs in a background thread while the references are computed here
    runs = {"bipm pairs default": []}
    for pol in policies:
        runs["bipm pairs %s" % pol] = ["--policy", pol]
    for name_, flags in a.extra:
        runs["bipm pairs %s" % name_] = flags
    if a.no_exposure_row:
        # diagnostic row: default options without exposure compensation
        runs["bipm pairs no-exposure-comp"] = ["--no-exposure-compensation"]
    if not a.window_row:
        pass
    elif window_ok:
        runs["bipm pairs window-unlimited"] = ["--max-frames", "0", "--max-seconds", "0", "--min-motion", "0",
                                              "--min-rotation", "0"]
    elif a.window_proxy:
        # the binary rejects "0 = no limit": the widest window it accepts instead
        # (1000 frames, 600 s, no motion skip), reported as a proxy
        runs["bipm pairs window-unlimited"] = ["--max-frames", "1000", "--max-seconds", "600", "--min-motion", "0"]
    cmds = {}
    for m, extra in runs.items():
        d = os.path.join(work, "runs", m.replace(" ", "_"))
        # --poses vo: the scenes' VO is exact and this bench measures the
        # fusion; the default pose refinement keeps exact VO (vo_refine.py's
        # "exact refined" rows) at twice and more the time per label
        cmds[m] = [bipm, "--threads", str(a.threads), "pairs", trav, "--calib", calib, "--out", d,
                   "--stride", str(stride), "--no-progress", "--poses", "vo"] + extra
    ipm_dir = os.path.join(work, "runs", "bipm_ipm")
    cmds["bipm ipm"] = [bipm, "--threads", str(a.threads), "ipm", trav, "--calib", calib, "--out", ipm_dir,
                        "--every", str(stride), "--no-progress"]
    errors = {}

    def worker():
        for m, c in cmds.items():
            try:
                _, times[m] = run(c)
            except Exception as e:  # noqa: BLE001
                errors[m] = str(e)
                log("FAILED %s: %s" % (m, str(e)[:500]))

    th = threading.Thread(target=worker)
    th.start()
    t0 = time.time()
    ipms = {ti: ref.plain_ipm(T, grid, ti) for ti in label_ts}
    stitched, wins = ref.plain_stitch_many(T, grid, label_ts)
    times["references"] = time.time() - t0
    th.join()
    report["commands"].setdefault(name, [" ".join(c) for c in cmds.values()])

    # ground truth from the default run
    def_dir = os.path.join(work, "runs", "bipm_pairs_default")
    man_def = read_manifest(def_dir)
    res = {}
    checks = {}
    def label_gt(ti):
        """The manifest row and ground truth of label ti (None, None if absent)."""
        row = man_def.get(ti)
        if row is None:
            return None, None
        return row, imread(os.path.join(def_dir, "%s_gt" % row["split"], row["id"] + ".png"))

    for ti in label_ts:
        row, gt = label_gt(ti)
        if gt is None:
            continue
        gtfree = imread(os.path.join(def_dir, "%s_gtfree" % row["split"], row["id"] + ".png"), cv2.IMREAD_GRAYSCALE)
        entry = {}
        img, cov = ipms[ti]
        entry["plain IPM"] = score(img, cov, gt)
        img, cov, _ = stitched[ti]
        entry["plain stitcher"] = score(img, cov, gt, gtfree)
        ipm_img = imread(os.path.join(ipm_dir, "ipm", "%d.png" % ti))
        ipm_mask = imread(os.path.join(ipm_dir, "mask", "%d.png" % ti), cv2.IMREAD_GRAYSCALE)
        if ipm_img is not None and ipm_mask is not None:
            entry["bipm ipm"] = score(ipm_img, ipm_mask > 0, gt)
        for m in runs:
            d = os.path.join(work, "runs", m.replace(" ", "_"))
            man = read_manifest(d)
            r = man.get(ti)
            if r is None or r.get("status") != "ok":
                continue
            lab = imread(os.path.join(d, "%s_B" % r["split"], r["id"] + ".png"))
            msk = imread(os.path.join(d, "%s_mask" % r["split"], r["id"] + ".png"), cv2.IMREAD_GRAYSCALE)
            if lab is None or msk is None:
                continue
            entry[m] = score(lab, msk > 0, gt, gtfree)
        entry["_has_gtfree"] = gtfree is not None
        res[ti] = entry
    # reference self-check: bayer code (first label of the first traversal of a resolution)
    if report.get("bayer_check_done", {}).get(width) is None and label_ts:
        ti = label_ts[0]
        row, gt = label_gt(ti)
        if gt is not None:
            bc = {}
            for code in ref.BAYER_CODES:
                img, cov = ref.plain_ipm(T, grid, ti, code)
                s = score(img, cov, gt)
                bc[code] = (s["psnr"][0], s["gain"])
            report.setdefault("bayer_check_done", {})[width] = bc
            checks["bayer"] = bc
    # independent GT check on every label: orthophoto resampled through gt/poses.csv
    gtc = []
    for ti in label_ts:
        row, gt = label_gt(ti)
        if gt is None:
            continue
        o = ref.gt_from_orthophoto(T, grid, ti)
        s = score(gt, np.ones(gt.shape[:2], bool), o)
        gtc.append(s["psnr"])
    gt_check = np.mean(np.array(gtc), axis=0).tolist() if gtc else None
    ipm_check = [res[t]["plain IPM"]["psnr"][0] for t in res]
    report["traversals"][name] = dict(seed=seed, variant=variant, width=width, height=height, stride=stride,
                                      labels=len(label_ts), eligible=n_e, meta=meta, times=times, errors=errors,
                                      gt_vs_ortho=gt_check, plain_ipm_near=float(np.mean(ipm_check)) if ipm_check else None,
                                      window_frames=[len(wins[t]) for t in label_ts])
    return res


# ---------------------------------------------------------------- report


def fmt(v, nd=2):
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else ("%.*f" % (nd, v))


def aggregate(per_seed):
    """per_seed: {seed: [score dicts]} -> mean over seeds of per-seed means, min, max (per band), etc."""
    seed_means = {}
    for s, lst in per_seed.items():
        if not lst:
            continue
        ps = np.array([d["psnr"] for d in lst], float)
        cv = np.array([d["cov"] for d in lst], float)
        tot = np.array([d["coverage"] for d in lst], float)
        with np.errstate(all="ignore"):
            seed_means[s] = dict(psnr=np.nanmean(ps, axis=0), cov=cv.mean(axis=0), coverage=tot.mean(), n=len(lst),
                                 obj=sum(d.get("obj_cells", 0) for d in lst),
                                 elig=sum(d.get("obj_elig", 0) for d in lst),
                                 has_obj=all("obj_cells" in d for d in lst))
    if not seed_means:
        return None
    P = np.array([m["psnr"] for m in seed_means.values()])
    C = np.array([m["cov"] for m in seed_means.values()])
    with np.errstate(all="ignore"):
        return dict(psnr=np.nanmean(P, axis=0), pmin=np.nanmin(P, axis=0), pmax=np.nanmax(P, axis=0),
                    cov=C.mean(axis=0), coverage=float(np.mean([m["coverage"] for m in seed_means.values()])),
                    cmin=float(np.min([m["coverage"] for m in seed_means.values()])),
                    cmax=float(np.max([m["coverage"] for m in seed_means.values()])),
                    n=sum(m["n"] for m in seed_means.values()), seeds=len(seed_means),
                    obj=sum(m["obj"] for m in seed_means.values()), elig=sum(m["elig"] for m in seed_means.values()),
                    has_obj=all(m["has_obj"] for m in seed_means.values()),
                    obj_pct_seeds=[100.0 * m["obj"] / m["elig"] if m["elig"] else float("nan")
                                   for m in seed_means.values()])


def build_report(a, report, results, methods):
    L = []
    commit = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], stdout=subprocess.PIPE,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--untracked-files=no"],
                           stdout=subprocess.PIPE, text=True).stdout.strip()
    L.append("# bipm label-quality benchmark")
    L.append("")
    L.append("- commit: %s%s; binary: %s (%s)" % (commit, " (dirty)" if dirty else "", a.bipm, report["version"]))
    L.append("- machine: %s, nproc %d; bipm --threads %d; wall time %.0f s" %
             (platform.node(), os.cpu_count(), a.threads, report["wall"]))
    L.append("- seeds %s, resolutions %s, variants %s, ~%d labels per traversal, synth supersample %d" %
             (",".join(map(str, a.seed_list)), ",".join(a.resolutions), ",".join(a.variants), a.labels, a.supersample))
    L.append("- grid %g-%g m x +-8 m at 0.05 m (%d x 320), TRUE calibration; PSNR after one global "
             % (GRID["x_min"], GRID["x_max"], round((GRID["x_max"] - GRID["x_min"]) / GRID["res"])) +
             "least-squares gain on each method's covered cells; mean over seeds of the per-seed mean over labels, "
             "[min-max over seeds]")
    L.append("- policies found in `bipm pairs --help`: %s; unlimited window (`--max-frames 0 --max-seconds 0 "
             "--min-motion 0 --min-rotation 0`): %s; traffic: %s" %
             (", ".join(report["policies"]), "accepted" if report["window_ok"] else "rejected by the binary (" + report["window_msg"] + ")" +
              ("; the row 'window-unlimited' is the PROXY --max-frames 1000 --max-seconds 600 --min-motion 0"
               if a.window_proxy else ""), report["traffic_mode"]))
    L.append("")
    checks = []
    for (res, var), per_method in results.items():
        agg = {m: aggregate(per_method.get(m, {})) for m in methods}
        # Unrounded band means, for whoever differences them (scripts/figures.py).
        report.setdefault("band_psnr", {})["%s %s" % (res, var)] = {
            m: [float(x) for x in g["psnr"]] for m, g in agg.items() if g is not None}
        L.append("## %s, %s" % (res, var))
        L.append("")
        hdr = "| method | " + " | ".join("%g-%g m" % b for b in BANDS) + " | coverage % | " + \
              " | ".join("Δ %g-%g" % b for b in BANDS) + " | labels |"
        L.append(hdr)
        L.append("|" + "---|" * (2 + 2 * len(BANDS) + 1))
        for m in methods:
            g = agg[m]
            if g is None:
                L.append("| %s | " % m + " | ".join(["n/a"] * (2 * len(BANDS) + 2)) + " |")
                continue
            base = None
            if m.startswith("bipm pairs"):
                base = agg.get("plain stitcher")
            elif m == "bipm ipm":
                base = agg.get("plain IPM")
            cells = ["%s [%s-%s]" % (fmt(g["psnr"][k]), fmt(g["pmin"][k], 1), fmt(g["pmax"][k], 1))
                     for k in range(len(BANDS))]
            cov = "%.1f [%.1f-%.1f]" % (100 * g["coverage"], 100 * g["cmin"], 100 * g["cmax"])
            if base is not None:
                d = ["%+.2f" % (g["psnr"][k] - base["psnr"][k]) for k in range(len(BANDS))]
            else:
                d = [""] * len(BANDS)
            L.append("| %s | %s | %s | %s | %d |" % (m, " | ".join(cells), cov, " | ".join(d), g["n"]))
        L.append("")
        L.append("Coverage per band (%):")
        L.append("")
        L.append("| method | " + " | ".join("%g-%g m" % b for b in BANDS) + " |")
        L.append("|" + "---|" * (1 + len(BANDS)))
        for m in methods:
            g = agg[m]
            if g is None:
                continue
            L.append("| %s | %s |" % (m, " | ".join("%.1f" % (100 * c) for c in g["cov"])))
        L.append("")
        # traffic object cells
        lab_methods = [m for m in methods if m.startswith("bipm pairs") or m == "plain stitcher"]
        if var == "traffic":
            if all(agg[m] is None or not agg[m]["has_obj"] for m in lab_methods):
                L.append("Object cells: n/a (no `<split>_gtfree/` written by this binary)")
            else:
                lat = agg.get("bipm pairs latest")
                L.append("| method | object cells % (gtfree >= 128) [min-max seeds] | object cells | vs latest |")
                L.append("|---|---|---|---|")
                for m in lab_methods:
                    g = agg[m]
                    if g is None or not g["has_obj"]:
                        continue
                    pct = 100.0 * g["obj"] / g["elig"] if g["elig"] else float("nan")
                    rel = (g["obj"] / lat["obj"]) if lat and lat["has_obj"] and lat["obj"] else float("nan")
                    L.append("| %s | %s [%s-%s] | %d | %s |" % (m, fmt(pct), fmt(min(g["obj_pct_seeds"])),
                                                              fmt(max(g["obj_pct_seeds"])), g["obj"], fmt(rel)))
            L.append("")
        # checks
        tag = "%s %s" % (res, var)
        ps = agg.get("plain stitcher")
        for m in [x for x in methods if x.startswith("bipm pairs")]:
            g = agg[m]
            if g is None or ps is None:
                checks.append(("n/a", tag, "%s: far >= plain stitcher +1.0 dB, near >= +0.5 dB" % m, "no result"))
                continue
            df, dn = g["psnr"][3] - ps["psnr"][3], g["psnr"][0] - ps["psnr"][0]
            checks.append(("PASS" if (df >= 1.0 and dn >= 0.5) else "FAIL", tag,
                           "%s: far band >= plain stitcher +1.0 dB, near band >= +0.5 dB" % m,
                           "far %+.2f dB, near %+.2f dB" % (df, dn)))
            dc = 100 * (g["coverage"] - ps["coverage"])
            checks.append(("PASS" if abs(dc) <= 1.0 else "FAIL", tag,
                           "%s: coverage as the plain stitcher's (within 1 %%)" % m,
                           "%.1f %% vs %.1f %% (%+.1f)" % (100 * g["coverage"], 100 * ps["coverage"], dc)))
        bi, pi = agg.get("bipm ipm"), agg.get("plain IPM")
        if bi is not None and pi is not None:
            dn = bi["psnr"][0] - pi["psnr"][0]
            checks.append(("PASS" if dn >= 0.5 else "FAIL", tag, "bipm ipm: near band >= plain IPM +0.5 dB",
                           "near %+.2f dB" % dn))
        de, un = agg.get("bipm pairs default"), agg.get("bipm pairs window-unlimited")
        if un is None or de is None:
            checks.append(("n/a", tag, "default window within 0.1 dB of unlimited in every band (not below)",
                           "unlimited window not accepted by the binary" if not report["window_ok"] else "no result"))
        else:
            dd = [de["psnr"][k] - un["psnr"][k] for k in range(len(BANDS))]
            # One-sided: the window's limits must not cost quality; where the
            # default is better (min_motion leaves out queued standstill views), fine.
            checks.append(("PASS" if all(x >= -0.1 for x in dd) else "FAIL", tag,
                           "default window within 0.1 dB of unlimited in every band (not below)" +
                           ("" if report["window_ok"] else " (PROXY: 1000 frames, 600 s, min-motion 0)"),
                           "default - unlimited: " + ", ".join("%+.2f" % x for x in dd) +
                           "; coverage %.1f vs %.1f %%" % (100 * de["coverage"], 100 * un["coverage"])))
        if var == "traffic":
            rb, lt = agg.get("bipm pairs robust"), agg.get("bipm pairs latest")
            if rb is None or lt is None or not rb["has_obj"] or not lt["has_obj"]:
                checks.append(("n/a", tag, "traffic: robust <= 2 % object cells and <= 50 % of latest's",
                               "no <split>_gtfree/ from this binary"))
            else:
                pct = 100.0 * rb["obj"] / rb["elig"] if rb["elig"] else float("nan")
                rel = rb["obj"] / lt["obj"] if lt["obj"] else 0.0
                checks.append(("PASS" if (pct <= 2.0 and rel <= 0.5) else "FAIL", tag,
                               "traffic: robust <= 2 % object cells and <= 50 % of latest's",
                               "%.2f %% object cells, %.2f x latest's (%d vs %d)" % (pct, rel, rb["obj"], lt["obj"])))
        if var == "clean":
            rb = agg.get("bipm pairs robust")
            pols = [agg.get("bipm pairs %s" % p) for p in report["policies"]]
            pols = [p for p in pols if p is not None]
            if rb is None or not pols:
                checks.append(("n/a", tag, "clean: robust within 0.3 dB of the best policy in every band", ""))
            else:
                best = [max(p["psnr"][k] for p in pols) for k in range(len(BANDS))]
                dd = [rb["psnr"][k] - best[k] for k in range(len(BANDS))]
                checks.append(("PASS" if all(x >= -0.3 for x in dd) else "FAIL", tag,
                               "clean: robust within 0.3 dB of the best policy in every band",
                               "robust - best-of-policies: " + ", ".join("%+.2f" % x for x in dd)))
    L.append("## Target checks")
    L.append("")
    L.append("```")
    for st, tag, what, detail in checks:
        L.append("%-4s  [%s] %s: %s" % (st, tag, what, detail))
    L.append("```")
    L.append("")
    L.append("## Reference self-checks")
    L.append("")
    bc = report.get("bayer_check_done", {})
    for w, codes in bc.items():
        L.append("- Bayer code check (plain IPM of the first label, width %d, 4-12 m band PSNR vs GT, gain): %s; "
                 "used: %s" % (w, ", ".join("%s %.2f dB (gain %.2f)" % (k, v[0], v[1]) for k, v in codes.items()),
                               ref.GBRG_CODE))
    L.append("- Ground-truth check: `<split>_gt` vs gt/orthophoto.png resampled through gt/poses.csv "
             "(PSNR per band, mean over labels) and plain IPM 4-12 m PSNR, per traversal:")
    for n, t in report["traversals"].items():
        L.append("  - %s: GT vs orthophoto %s dB; plain IPM near %s dB" % (
            n, "/".join(fmt(x, 1) for x in t["gt_vs_ortho"]) if t.get("gt_vs_ortho") else "n/a",
            fmt(t.get("plain_ipm_near"))))
    L.append("")
    L.append("## Traversals")
    L.append("")
    L.append("| traversal | frames | v start/end m/s | standstill s | exposure | jitter | stride | labels | "
             "plain window frames | synth s | refs s | bipm runs s | errors |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n, t in report["traversals"].items():
        m = t["meta"]
        tm = t["times"]
        bt = sum(v for k, v in tm.items() if k.startswith("bipm"))
        L.append("| %s | %d | %.1f/%.1f | %.1f | %.2f | %.2f | %d | %d | %s | %.1f | %.1f | %.1f | %s |" %
                 (n, m["frames"], m["speed_start"], m["speed_end"], m["standstill_s"], m["exposure"], m["jitter"],
                  t["stride"], t["labels"], "%d-%d" % (min(t["window_frames"]), max(t["window_frames"]))
                  if t["window_frames"] else "-", tm.get("synth", 0), tm.get("references", 0), bt,
                  "; ".join("%s: %s" % (k, v.splitlines()[-1][:160]) for k, v in t["errors"].items()) or ""))
    L.append("")
    return "\n".join(L) + "\n", checks


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bipm", default=os.environ.get("BIPM", os.path.join(REPO, "build", "apps", "bipm")))
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds (1..N); default 3, quick 1")
    ap.add_argument("--seed-list", default=None, help="explicit comma-separated seeds (overrides --seeds)")
    ap.add_argument("--resolutions", default=None, help="comma list of WxH (default 640x480,1280x960)")
    ap.add_argument("--variants", default=None, help="comma list of clean,jitter,traffic (default all)")
    ap.add_argument("--labels", type=int, default=None, help="labels per traversal (default 6, quick 4)")
    ap.add_argument("--label-seconds", type=float, default=None,
                    help="seconds of the drive that hold the labels (default 3, quick 2)")
    ap.add_argument("--supersample", type=int, default=None, help="synth rays per pixel per axis (default 1: the 2x2 default of synth costs 4x)")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--out", default=os.path.join(REPO, "out", "label_quality"))
    ap.add_argument("--quick", action="store_true", help="1 seed, 640x480 only, 4 labels, supersample 1")
    ap.add_argument("--no-window-proxy", dest="window_proxy", action="store_false",
                    help="when the binary rejects --max-frames 0 etc., mark the window check n/a instead of "
                         "running the widest accepted window (--max-frames 1000 --max-seconds 600 --min-motion 0)")
    ap.add_argument("--no-exposure-row", action="store_true",
                    help="also run bipm pairs --no-exposure-compensation (diagnostic row)")
    ap.add_argument("--policies", default=None,
                    help="comma list: only these policy rows (default: every policy --help lists)")
    ap.add_argument("--extra", action="append", default=[], metavar="NAME:FLAGS",
                    help="an extra bipm pairs row, e.g. 'views12:--robust-views 12' (repeatable)")
    ap.add_argument("--no-window-row", dest="window_row", action="store_false",
                    help="skip the unlimited-window row")
    ap.add_argument("--keep", action="store_true", help="keep rendered traversals (re-used by a later run)")
    ap.add_argument("--far-edge", type=float, default=36.0,
                    help="grid far edge x_max, m (default 36; four equal bands from 4 m; drives lengthen with it)")
    a = ap.parse_args()
    set_far_edge(a.far_edge)
    q = a.quick
    a.seed_list = ([int(s) for s in a.seed_list.split(",")] if a.seed_list
                   else list(range(1, 1 + (a.seeds or (1 if q else 3)))))
    a.resolutions = (a.resolutions or ("640x480" if q else "640x480,1280x960")).split(",")
    a.variants = (a.variants or "clean,jitter,traffic").split(",")
    a.labels = a.labels or (4 if q else 6)
    a.label_seconds = a.label_seconds or (2.0 if q else 3.0)
    a.supersample = a.supersample or 1
    a.bipm = os.path.abspath(a.bipm)
    a.extra = [(e.split(":", 1)[0], e.split(":", 1)[1].split()) for e in a.extra]
    if not os.access(a.bipm, os.X_OK):
        sys.exit("label_quality: no bipm binary at %s (set BIPM=path)" % a.bipm)
    os.makedirs(a.out, exist_ok=True)
    t_start = time.time()
    report = {"traversals": {}, "commands": {}}
    p, _ = run([a.bipm, "version"], check=False)
    report["version"] = (p.stdout.strip().splitlines() or ["?"])[0]
    report["policies"] = detect_policies(a.bipm)
    if a.policies:
        report["policies"] = [p for p in report["policies"] if p in a.policies.split(",")]
    report["traffic_mode"], msg = detect_traffic(a.bipm, os.path.join(a.out, "work"))
    report["traffic_mode"] = ("objects.traffic: random" if report["traffic_mode"] == "traffic"
                              else "objects.count: 8 (scripted story; objects.traffic rejected: %s)" % " ".join(msg))
    traffic_key = "traffic" if report["traffic_mode"].startswith("objects.traffic") else "count"
    log("policies:", report["policies"], "| traffic:", report["traffic_mode"])
    window_ok = None
    window_msg = ""
    methods = ["plain IPM", "bipm ipm", "plain stitcher", "bipm pairs default"] + \
        ["bipm pairs %s" % p for p in report["policies"]] + ["bipm pairs %s" % n for n, _ in a.extra] + \
        (["bipm pairs window-unlimited"] if a.window_row else []) + \
        (["bipm pairs no-exposure-comp"] if a.no_exposure_row else [])
    results = {}
    for res in a.resolutions:
        w, h = [int(x) for x in res.split("x")]
        for var in a.variants:
            results.setdefault((res, var), {})
            for seed in a.seed_list:
                name = "s%d_%s_%s" % (seed, res, var) + ("" if a.far_edge == 36.0 else "_x%g" % a.far_edge)
                if window_ok is None:
                    # dry run once on the first traversal: is "0 = no limit" accepted?
                    work = os.path.join(a.out, "work", name)
                    opts, _ = plan_scene(seed, var, w, h, a.label_seconds, traffic_key)
                    opts["camera"]["supersample"] = a.supersample
                    os.makedirs(work, exist_ok=True)
                    cfg = os.path.join(work, "synth_config.yaml")
                    write_yaml(cfg, opts)
                    trav = os.path.join(work, "trav")
                    if not os.path.exists(os.path.join(trav, "synth.yaml")):
                        shutil.rmtree(trav, ignore_errors=True)
                        run([a.bipm, "--threads", str(a.threads), "synth", "--config", cfg, "--out", trav])
                    write_calibration(os.path.join(work, "calib.yaml"), trav, w, h)
                    p, _ = run([a.bipm, "pairs", trav, "--calib", os.path.join(work, "calib.yaml"), "--out",
                                os.path.join(work, "dry"), "--dry-run", "--max-frames", "0", "--max-seconds", "0",
                                "--min-motion", "0", "--min-rotation", "0"], check=False)
                    window_ok = p.returncode == 0
                    window_msg = (p.stdout.strip().splitlines() or [""])[-1][:200]
                    report["window_ok"], report["window_msg"] = window_ok, window_msg
                    log("unlimited window accepted:", window_ok, window_msg)
                r = bench_traversal(a, a.bipm, name, seed, var, w, h, report["policies"], traffic_key, window_ok,
                                    report)
                for ti, entry in r.items():
                    for m, s in entry.items():
                        if m.startswith("_"):
                            continue
                        results[(res, var)].setdefault(m, {}).setdefault(seed, []).append(s)
                if not a.keep:
                    shutil.rmtree(os.path.join(a.out, "work", name, "trav"), ignore_errors=True)
                    shutil.rmtree(os.path.join(a.out, "work", name, "runs"), ignore_errors=True)
                # partial report after every traversal (a long run can be read while it goes)
                report["wall"] = time.time() - t_start
                text, _ = build_report(a, report, results, methods)
                with open(os.path.join(a.out, "label_quality.partial.md"), "w") as f:
                    f.write(text)
    report["wall"] = time.time() - t_start
    text, checks = build_report(a, report, results, methods)
    text += "## Commands (first traversal)\n\n```\n" + "\n".join(next(iter(report["commands"].values()), [])) + \
        "\n```\n"
    with open(os.path.join(a.out, "label_quality.md"), "w") as f:
        f.write(text)
    with open(os.path.join(a.out, "label_quality.yaml"), "w") as f:
        yaml.safe_dump({"far_edge": GRID["x_max"], "traversals": report["traversals"],
                        "band_psnr": report.get("band_psnr", {})}, f, sort_keys=False)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
