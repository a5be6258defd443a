#!/usr/bin/python3
"""`bipm pairs` beside an SDK-style label builder (issue 17, item 4).

The peer builds the same labels (latest overwrite: later frames overwrite
earlier ones wherever they see a cell) on the same BEV grid and with the same
candidate window as bipm's defaults, the way a user of the Oxford RobotCar SDK
would write it, in numpy / OpenCV / scipy, without bipm code:

- every frame is read (cv2.imread of the Bayer PNG), demosaiced with
  cv2.cvtColor (GBRG: lq_reference.GBRG_CODE) and undistorted the SDK's way
  (camera_model.undistort: scipy.ndimage.map_coordinates per channel, order 1,
  through the models/ distortion LUT);
- the undistorted frame j is warped into label i's grid with
  cv2.warpPerspective and the frame-pair homography (BEV cell -> road plane
  -> vehicle i -> VO-chained vehicle j -> camera j -> pinhole K), cells behind
  the camera and outside the image or on the bonnet (calibration ego_mask
  bonnet_row) left out;
- per label it writes what `bipm pairs` writes without ground truth (5
  images, cv2.imwrite): the front image (undistorted, resized to half, INTER_AREA),
  the label, the IPM of frame i alone, the coverage mask and the 16-bit
  provenance.

Two variants: `naive` decodes (read + demosaic + undistort) every frame again
for every label that uses it; `cached` decodes each frame once and keeps it
while later labels need it. The window follows bipm's defaults
(lib/pipeline/pairs.cc SelectCandidates): j = i, i+1, ... within 30 s, skipping
frames that moved less than 0.1 m and turned less than 0.02 rad since the last
accepted one, until camera j has passed the grid's far edge or no longer sees
a lattice of every 8th cell of grid i.

The script then runs `bipm --threads 1 pairs` (policy latest, the peer's
fusion, and the default robust) on the same traversal, with --min-coverage 0
and --no-ground-truth so every label writes the same five images, and prints
labels/s of each and their ratios as a Markdown table. The naive peer is slow:
it builds --naive-labels labels spread over the traversal and the full run is
extrapolated from their window lengths (the table says so).

Traversal reading (timestamps, VO chaining, the SDK camera model) comes from
lq_reference.py, which reads these traversals in SDK style for the
label-quality benchmark.

Usage:
  scripts/bench/sdk_peer.py TRAVERSAL --calib calib/synth/demo.yaml \
      --bipm build/apps/bipm --work-dir /tmp/peer [--naive-labels 4] [--stride 1]
"""
import argparse
import json
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import time

import cv2
import numpy as np
import scipy
import yaml
from scipy.ndimage import map_coordinates

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lq_reference as ref  # noqa: E402

REPO = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
# bipm's default window (PairsOptions, lib/pipeline/pairs.h).
MAX_SECONDS = 30.0
MIN_MOTION = 0.1
MIN_ROTATION = 0.02
LATTICE = 8  # SeesGrid's lattice step
NO_PROVENANCE = 65535


def log(*a):
    print("[peer %s]" % time.strftime("%H:%M:%S"), *a, file=sys.stderr, flush=True)


class SdkTraversal(ref.Traversal):
    """A traversal as an SDK user reads it (lq_reference.Traversal, but with
    the user's calibration for the road plane, extrinsics and ego mask
    instead of the synthetic ground truth)."""

    def __init__(self, trav, calib):
        cam_cfg = calib["camera"]
        assert cam_cfg.get("bayer", "GBRG") in ("GBRG", ""), "the RobotCar stereo images are GBRG"
        self.dir = trav
        self.timestamps = ref.read_timestamps(trav)
        self.index = {t: k for k, t in enumerate(self.timestamps)}
        self.vo = ref.read_vo_abs(trav)
        self.cam = ref.Camera(trav, cam_cfg["model"].get("sdk_name") or "stereo_narrow_left")
        self.cam.vehicle_from_camera = ref.se3_from_xyzrpy(cam_cfg["vehicle_from_camera"])
        self.cam.set_size(int(cam_cfg["width"]), int(cam_cfg["height"]))
        self.bayer_code = ref.GBRG_CODE
        plane = calib["road_plane"]
        self.height, self.pitch, self.roll = float(plane["height"]), float(plane["pitch"]), float(plane["roll"])
        _, ry, rx = ref.rot_rpy(self.roll, self.pitch, 0.0)
        rfv = np.eye(4)
        rfv[:3, :3] = ry @ rx
        rfv[:3, 3] = (0, 0, -self.height)
        self.road_from_vehicle = rfv
        self.vehicle_from_road = np.linalg.inv(rfv)
        w, h = self.cam.width, self.cam.height
        # camera_model.undistort's table: (row, col) raw position of every
        # undistorted pixel, as map_coordinates takes it.
        self.sdk_lut = np.stack([self.cam.luty.astype(np.float64), self.cam.lutx.astype(np.float64)])
        bonnet_row = int(calib.get("ego_mask", {}).get("bonnet_row", -1))
        inside = (self.cam.lutx >= 0) & (self.cam.lutx <= w - 1) & (self.cam.luty >= 0) & (self.cam.luty <= h - 1)
        if bonnet_row >= 0:
            inside &= self.cam.luty < bonnet_row - 1
        self.valid = np.where(inside, 255, 0).astype(np.uint8)  # undistorted pixels showing the road
        self.K = np.array([[self.cam.fx, 0, self.cam.cx], [0, self.cam.fy, self.cam.cy], [0, 0, 1.0]])

    def decode(self, ts, times):
        """Read + demosaic + SDK undistort; BGRA with alpha = valid pixel."""
        t0 = time.perf_counter()
        bgr = self.bgr(ts)  # lq_reference: cv2.imread + cv2.cvtColor(GBRG)
        t1 = time.perf_counter()
        und = np.rollaxis(np.array([map_coordinates(bgr[:, :, c], self.sdk_lut, order=1)
                                    for c in range(bgr.shape[2])]), 0, 3).astype(bgr.dtype)
        # The SDK's result is channel-major in memory; made C-contiguous once
        # here, else OpenCV copies it on every warp (10x the warp's time).
        bgra = np.ascontiguousarray(np.dstack([und, self.valid]))
        t2 = time.perf_counter()
        times["read + demosaic"] += t1 - t0
        times["undistort"] += t2 - t1
        return bgra


class Grid:
    def __init__(self, bev):
        self.x_min, self.x_max = float(bev["x_min"]), float(bev["x_max"])
        self.y_min, self.y_max = float(bev["y_min"]), float(bev["y_max"])
        self.res = float(bev["resolution"])
        self.rows = int(round((self.x_max - self.x_min) / self.res))
        self.cols = int(round((self.y_max - self.y_min) / self.res))
        # BEV pixel (col, row, 1) -> road point (x, y, 0, 1).
        r = self.res
        self.road_from_pixel = np.array([[0, -r, self.x_max - 0.5 * r],
                                         [r, 0, self.y_min + 0.5 * r],
                                         [0, 0, 0],
                                         [0, 0, 1.0]])
        c, rr = np.meshgrid(np.arange(self.cols, dtype=np.float64), np.arange(self.rows, dtype=np.float64))
        self.pix = np.stack([c, rr, np.ones_like(c)])  # 3 x rows x cols
        lat_r = np.arange(0, self.rows, LATTICE)
        lat_c = sorted(set(list(range(0, self.cols, LATTICE)) + [self.cols - 1]))
        lc, lr = np.meshgrid(np.array(lat_c, dtype=np.float64), lat_r.astype(np.float64))
        self.lattice = np.stack([lc.ravel(), lr.ravel(), np.ones(lc.size)])


def homography(trav, grid, ti, tj):
    """Undistorted pixel (u, v, w) of frame j for BEV pixel (col, row, 1) of grid i."""
    cam = trav.cam
    p = (cam.image_from_camera @ np.linalg.inv(cam.vehicle_from_camera) @ trav.vj_from_vi(ti, tj)
         @ trav.vehicle_from_road @ grid.road_from_pixel)
    return trav.K @ p[:3, :]


def sees_grid(trav, grid, h):
    q = h @ grid.lattice
    w = q[2]
    ok = w > 0.1
    u = np.where(ok, q[0] / np.where(ok, w, 1), -1)
    v = np.where(ok, q[1] / np.where(ok, w, 1), -1)
    ui, vi = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
    ok &= (ui >= 0) & (ui < trav.cam.width) & (vi >= 0) & (vi < trav.cam.height)
    return bool(np.any(trav.valid[vi[ok], ui[ok]] == 255))


def window(trav, grid, ti):
    """bipm's default candidate window of label ti (see the module doc)."""
    k = trav.index[ti]
    out = []
    last = np.eye(4)  # i_from_j of the last accepted candidate
    for tj in trav.timestamps[k:]:
        if (tj - ti) * 1e-6 > MAX_SECONDS or tj not in trav.vo:
            break
        if trav.camera_x_in_road_i(ti, tj) > grid.x_max:
            break
        i_from_j = np.linalg.inv(trav.vj_from_vi(ti, tj))
        if tj != ti:
            step = np.linalg.inv(last) @ i_from_j
            angle = np.arccos(np.clip((np.trace(step[:3, :3]) - 1) / 2, -1, 1))
            if np.linalg.norm(step[:3, 3]) < MIN_MOTION and angle < MIN_ROTATION:
                continue
            if not sees_grid(trav, grid, homography(trav, grid, ti, tj)):
                break
        out.append(tj)
        last = i_from_j
    return out


def build_label(trav, grid, ti, js, frame, out_dir, times):
    """Latest overwrite of the frames js into grid ti; writes the 5 images."""
    label = np.zeros((grid.rows, grid.cols, 3), np.uint8)
    covered = np.zeros((grid.rows, grid.cols), bool)
    prov = np.full((grid.rows, grid.cols), NO_PROVENANCE, np.uint16)
    ipm = front = None
    for tj in js:
        img = frame(tj)
        t0 = time.perf_counter()
        h = homography(trav, grid, ti, tj)
        in_front = np.tensordot(h[2], grid.pix, axes=1) > 0.1
        warped = cv2.warpPerspective(img, h, (grid.cols, grid.rows),
                                     flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        valid = (warped[:, :, 3] == 255) & in_front
        np.copyto(label, warped[:, :, :3], where=valid[:, :, None])
        covered |= valid
        np.copyto(prov, trav.index[tj] - trav.index[ti], where=valid)
        if tj == ti:
            ipm = np.where(valid[:, :, None], warped[:, :, :3], 0).astype(np.uint8)
            front = cv2.resize(img[:, :, :3], (trav.cam.width // 2 // 16 * 16, trav.cam.height // 2 // 16 * 16),
                               interpolation=cv2.INTER_AREA)
        times["warp + overwrite"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    name = "%d.png" % ti
    for folder, image in (("A", front), ("B", label), ("ipm", ipm),
                          ("mask", np.where(covered, 255, 0).astype(np.uint8)), ("provenance", prov)):
        cv2.imwrite(os.path.join(out_dir, folder, name), image)
    times["png + write"] += time.perf_counter() - t0
    return label, covered


def make_dirs(out_dir):
    shutil.rmtree(out_dir, ignore_errors=True)
    for folder in ("A", "B", "ipm", "mask", "provenance"):
        os.makedirs(os.path.join(out_dir, folder))


def new_times():
    return {"read + demosaic": 0.0, "undistort": 0.0, "warp + overwrite": 0.0, "png + write": 0.0}


def run_naive(trav, grid, labels, wins, out_dir):
    make_dirs(out_dir)
    times = new_times()
    decodes = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for ti in labels:
        def frame(tj):
            nonlocal decodes
            decodes += 1
            return trav.decode(tj, times)
        build_label(trav, grid, ti, wins[ti], frame, out_dir, times)
    return time.perf_counter() - t0, time.process_time() - c0, times, decodes


def run_cached(trav, grid, labels, wins, out_dir):
    make_dirs(out_dir)
    times = new_times()
    cache = {}
    decodes = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for ti in labels:
        for tj in [t for t in cache if t < ti]:  # windows only go forward
            del cache[tj]

        def frame(tj):
            nonlocal decodes
            if tj not in cache:
                decodes += 1
                cache[tj] = trav.decode(tj, times)
            return cache[tj]
        build_label(trav, grid, ti, wins[ti], frame, out_dir, times)
    return time.perf_counter() - t0, time.process_time() - c0, times, decodes


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_bipm(a, extra, out_dir):
    shutil.rmtree(out_dir, ignore_errors=True)
    # --poses vo: the peer places its views by VO too (pose refinement's
    # time is vo_refine.py's)
    cmd = [a.bipm, "--threads", "1", "pairs", a.traversal, "--calib", a.calib, "--out", out_dir,
           "--no-ground-truth", "--no-progress", "--min-coverage", "0", "--stride", str(a.stride),
           "--poses", "vo"] + extra
    t0, c0 = time.perf_counter(), children_cpu()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    dt, cpu = time.perf_counter() - t0, children_cpu() - c0
    if p.returncode != 0:
        raise RuntimeError("bipm pairs failed:\n" + p.stdout[-3000:])
    records = {}
    with open(os.path.join(out_dir, "manifest.jsonl")) as f:
        for line in f:
            if line.strip():
                r = json.loads(line)
                records[r["timestamp"]] = r
    return dt, cpu, records, " ".join(cmd), p.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("traversal")
    ap.add_argument("--calib", required=True, help="bipm calibration YAML (grid, road plane, camera)")
    ap.add_argument("--bipm", default=os.path.join(REPO, "build", "apps", "bipm"), help="bipm executable")
    ap.add_argument("--work-dir", required=True, help="scratch directory (outputs of every builder)")
    ap.add_argument("--stride", type=int, default=1, help="a label every N-th frame (as bipm --stride)")
    ap.add_argument("--naive-labels", type=int, default=4,
                    help="labels the naive peer builds, spread over the traversal (0 = all)")
    ap.add_argument("--cached-labels", type=int, default=0, help="labels the cached peer builds (0 = all)")
    ap.add_argument("--skip-robust", action="store_true", help="do not time bipm's default policy too")
    a = ap.parse_args()
    cv2.setNumThreads(1)  # one thread, as bipm --threads 1
    with open(a.calib) as f:
        calib = yaml.safe_load(f)
    load_before = os.getloadavg()
    os.makedirs(a.work_dir, exist_ok=True)

    # bipm first (its own process; wall time of the whole command): the
    # peer's fusion with bipm's default exposure compensation, the peer's
    # labels exactly (no exposure compensation), and bipm's default policy.
    variants = [("bipm pairs --policy latest", ["--policy", "latest"], "bipm_latest"),
                ("bipm pairs --policy latest --no-exposure-compensation",
                 ["--policy", "latest", "--no-exposure-compensation"], "bipm_latest_noexp")]
    if not a.skip_robust:
        variants.append(("bipm pairs (default policy robust)", [], "bipm_robust"))
    bipm_runs = []
    for name, extra, folder in variants:
        log(name + " --threads 1")
        seconds, cpu, recs, cmd, out = run_bipm(a, extra, os.path.join(a.work_dir, folder))
        m = re.search(r"frames decoded (\d+)", out)
        bipm_runs.append((name, seconds, cpu, recs, cmd, int(m.group(1)) if m else -1))
    _, bipm_s, bipm_cpu, records, bipm_cmd, _ = bipm_runs[0]
    bipm_rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0

    t_setup, c_setup = time.perf_counter(), time.process_time()
    trav = SdkTraversal(a.traversal, calib)
    grid = Grid(calib["bev"])
    labels = trav.timestamps[::a.stride]
    wins = {ti: window(trav, grid, ti) for ti in labels}
    setup_s, setup_cpu = time.perf_counter() - t_setup, time.process_time() - c_setup
    n_labels = len(labels)
    total_frames = sum(len(w) for w in wins.values())
    # The windows against bipm's (frames_considered of its manifest).
    same = sum(1 for ti in labels if ti in records and records[ti]["frames_considered"] == len(wins[ti]))
    bipm_frames = sum(records[ti]["frames_considered"] for ti in labels if ti in records)

    # Cached peer: every label (or the first --cached-labels).
    cached_labels = labels if a.cached_labels <= 0 else labels[:a.cached_labels]
    log("cached peer: %d labels" % len(cached_labels))
    cached_s, cached_c, cached_times, cached_decodes = run_cached(trav, grid, cached_labels, wins,
                                                                  os.path.join(a.work_dir, "peer_cached"))
    cached_frames = sum(len(wins[ti]) for ti in cached_labels)
    # Extrapolated by the labels where not all were built (decodes scale with them).
    cached_full = setup_s + cached_s * n_labels / len(cached_labels)
    cached_full_cpu = setup_cpu + cached_c * n_labels / len(cached_labels)

    # Naive peer: --naive-labels labels spread over the traversal.
    if a.naive_labels <= 0 or a.naive_labels >= n_labels:
        naive_labels = labels
    else:
        naive_labels = [labels[int(round(k * (n_labels - 1) / (a.naive_labels - 1)))] if a.naive_labels > 1
                        else labels[n_labels // 2] for k in range(a.naive_labels)]
        naive_labels = sorted(set(naive_labels))
    log("naive peer: %d labels" % len(naive_labels))
    naive_s, naive_c, naive_times, naive_decodes = run_naive(trav, grid, naive_labels, wins,
                                                             os.path.join(a.work_dir, "peer_naive"))
    naive_frames = sum(len(wins[ti]) for ti in naive_labels)
    # Its time is a decode per window frame plus a little per label: scale by
    # the window frames of the whole run.
    naive_full = setup_s + naive_s * total_frames / max(naive_frames, 1)
    naive_full_cpu = setup_cpu + naive_c * total_frames / max(naive_frames, 1)
    peer_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    load_after = os.getloadavg()

    # The peer's labels against bipm latest's, where both cover a cell.
    diffs, cov_peer, cov_bipm = [], [], []
    for ti in naive_labels:
        r = records.get(ti)
        if r is None or r["status"] != "ok":
            continue
        b = cv2.imread(os.path.join(a.work_dir, "bipm_latest", r["split"] + "_B", r["id"] + ".png"))
        bm = cv2.imread(os.path.join(a.work_dir, "bipm_latest", r["split"] + "_mask", r["id"] + ".png"), 0) > 0
        p = cv2.imread(os.path.join(a.work_dir, "peer_naive", "B", "%d.png" % ti))
        pm = cv2.imread(os.path.join(a.work_dir, "peer_naive", "mask", "%d.png" % ti), 0) > 0
        both = bm & pm
        if both.any():
            diffs.append(float(np.abs(b.astype(np.int32) - p.astype(np.int32))[both].mean()))
        cov_peer.append(pm.mean())
        cov_bipm.append(bm.mean())

    ok = sum(1 for r in records.values() if r["status"] == "ok")
    # Rows: name, labels built (text), window frames, decodes, wall s, CPU s
    # (both for all n_labels).
    rows = []
    for name, seconds, cpu, recs, _, decodes in bipm_runs:
        rows.append((name, "%d" % n_labels, sum(r["frames_considered"] for r in recs.values()), decodes,
                     seconds, cpu))
    cached_note = "" if len(cached_labels) == n_labels else " (first %d, extrapolated)" % len(cached_labels)
    rows.append(("SDK peer, cached (each frame decoded once)", "%d%s" % (len(cached_labels), cached_note),
                 cached_frames, cached_decodes, cached_full, cached_full_cpu))
    naive_note = "" if len(naive_labels) == n_labels else \
        " of %d, extrapolated by window frames (%d of %d)" % (n_labels, naive_frames, total_frames)
    rows.append(("SDK peer, naive (frames decoded again per label)", "%d%s" % (len(naive_labels), naive_note),
                 naive_frames, naive_decodes, naive_full, naive_full_cpu))
    naive_wall, naive_cpu = naive_full, naive_full_cpu
    cached_wall, cached_cpu = cached_full, cached_full_cpu
    L = []
    L.append("traversal %s: %d frames, %dx%d, %d labels (stride %d), grid %d x %d at %.3g m (x %.3g..%.3g m, "
             "y %.3g..%.3g m), window: bipm defaults" %
             (a.traversal, len(trav.timestamps), trav.cam.width, trav.cam.height, n_labels, a.stride, grid.rows,
              grid.cols, grid.res, grid.x_min, grid.x_max, grid.y_min, grid.y_max))
    L.append("windows: peer %.1f frames per label on average, bipm %.1f (frames_considered); equal for %d of %d labels"
             % (total_frames / n_labels, bipm_frames / max(len(records), 1), same, n_labels))
    L.append("bipm: %s (%d written); 5 outputs per label: A, B, ipm, mask, provenance" % (bipm_cmd, ok))
    L.append("")
    L.append("| builder (1 thread) | labels built | window frames | frame decodes | wall s | labels/s (wall) "
             "| x naive peer (wall) | x cached peer (wall) | CPU s | x naive peer (CPU) | x cached peer (CPU) |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, built, frames, decodes, wall, cpu in rows:
        L.append("| %s | %s | %d | %d | %.2f | %.3f | %.1f | %.2f | %.2f | %.1f | %.2f |" %
                 (name, built, frames, decodes, wall, n_labels / wall, naive_wall / wall, cached_wall / wall,
                  cpu, naive_cpu / cpu, cached_cpu / cpu))
    L.append("")
    L.append("(wall s: the whole bipm command, or the peer with its setup; CPU s: user + system time of the "
             "bipm process, or of the peer; both for all %d labels. On a busy machine the CPU ratios are "
             "the steadier ones.)" % n_labels)
    L.append("")
    w_naive, w_cached = naive_wall / bipm_s, cached_wall / bipm_s
    c_naive, c_cached = naive_cpu / bipm_cpu, cached_cpu / bipm_cpu
    L.append("targets (issue 17), bipm --policy latest: vs naive peer >= 100x: %.1fx wall, %.1fx CPU (%s); "
             "vs cached peer >= 30x: %.2fx wall, %.2fx CPU (%s)" %
             (w_naive, c_naive, "met" if min(w_naive, c_naive) >= 100 else "missed",
              w_cached, c_cached, "met" if min(w_cached, c_cached) >= 30 else "missed"))
    L.append("")
    L.append("peer seconds per step (peer setup %.2f s: VO, LUT, windows, counted in both peers):" % setup_s)
    L.append("")
    L.append("| step | naive s | naive ms per window frame | cached s | cached ms per label |")
    L.append("|---|---|---|---|---|")
    for step in new_times():
        L.append("| %s | %.2f | %.1f | %.2f | %.1f |" % (
            step, naive_times[step], 1e3 * naive_times[step] / max(naive_frames, 1), cached_times[step],
            1e3 * cached_times[step] / max(len(cached_labels), 1)))
    L.append("")
    if diffs:
        L.append("peer labels vs bipm latest (the naive peer's %d labels): coverage %.3f vs %.3f, mean |difference| "
                 "%.1f levels over the cells both cover" % (len(diffs), np.mean(cov_peer), np.mean(cov_bipm),
                                                            np.mean(diffs)))
    L.append("peak RSS: bipm %.0f MiB (largest child), peer %.0f MiB (this process)" % (bipm_rss, peer_rss))
    L.append("machine: %s, %d cores, load average %.2f / %.2f / %.2f before, %.2f / %.2f / %.2f after; "
             "python %s, OpenCV %s (1 thread), numpy %s, scipy %s" %
             (platform.node(), os.cpu_count(), *load_before, *load_after, platform.python_version(),
              cv2.__version__, np.__version__, scipy.__version__))
    print("\n".join(L))


if __name__ == "__main__":
    main()
