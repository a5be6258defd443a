#!/usr/bin/python3
"""The speed figures the README quotes, measured on this machine (issue 19, item 8).

Runs, one after another (nothing else should run meanwhile; ratios are the
steadier part on a shared machine):

  synth      `bipm synth --preset demo` (600 frames, 1280x960, supersample 2): wall, CPU-s
  ipm        `bipm ipm --bench` on a 96-frame demo clip (supersample 1): ms per frame of
             decode+demosaic, anti-aliased IPM, point IPM, undistort+warp (one thread);
             then the whole `bipm ipm` command on the clip: frames/s
  bench      `bipm bench` on the clip (1 and 2 threads): labels/s, x decode floor,
             x I/O floor, peak RSS, and its step table (verbatim in bench.md)
  rss        `bipm bench` (1 thread, a label every 25 frames) on the demo preset at 600
             frames and on a 2,400-frame drive with the same story in seconds (its phase
             fractions scaled by 600/2,400: the same braking, standstill, acceleration
             and lane change, then a longer cruise); supersample 1, rendered for it and
             removed: peak RSS
  peer       scripts/bench/sdk_peer.py on the clip: bipm (1 thread) against an SDK-style
             builder, naive and cached (verbatim in peer.md)
  calibrate  `bipm calibrate` on the 600-frame traversal from a plane 0.15 m / 2 deg / 2 deg
             off (as scripts/demo.sh): wall, CPU-s, error against the true plane
  eval       `bipm eval` of a full-size generator (ngf 32, 256x256 -> 256x128; one
             training iteration, exported to ONNX) on 16 pairs of scripts/ist_gan/synthetic.py
             --scale 4: images/s and the share of time outside the network

Writes OUT/speed.json (every figure), OUT/speed.md (the table this prints),
OUT/bench.md and OUT/peer.md; scripts/figures.py builds the README and docs
blocks from them.

Usage:
  scripts/bench/speed.py --bipm build/apps/bipm --out /tmp/speed [--threads 2]
      [--only synth,ipm,bench,rss,peer,calibrate,eval] [--frames 96] [--naive-labels 2]
"""
import argparse
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import time

import yaml

REPO = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
PY = "/usr/bin/python3"
CALIB = os.path.join(REPO, "calib", "synth", "demo.yaml")
STEPS = ["synth", "ipm", "bench", "rss", "peer", "calibrate", "eval"]


def log(*a):
    print("[speed %s]" % time.strftime("%H:%M:%S"), *a, file=sys.stderr, flush=True)


def timed(cmd, log_path, **kw):
    """Runs cmd (output to log_path); returns (wall s, CPU s of the child, stdout text)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    with open(log_path, "w") as f:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=f, text=True, **kw)
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log_path, "a") as f:
        f.write(p.stdout)
    if p.returncode != 0:
        sys.exit("speed: %s failed (exit %d); see %s" % (" ".join(cmd[:3]), p.returncode, log_path))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, p.stdout


def number(pattern, text, what):
    m = re.search(pattern, text)
    if not m:
        sys.exit("speed: no %s in the output (pattern %r)" % (what, pattern))
    return float(m.group(1))


def table_rows(text, first_cell):
    """Rows (lists of cells) of the Markdown tables in text whose first cell matches."""
    rows = []
    for line in text.splitlines():
        if line.startswith("|") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if re.match(first_cell, cells[0]):
                rows.append(cells)
    return rows


# Peak RSS against the traversal's length (issue 17: the same at 600 and 2,400 frames).
RSS_FRAMES = (600, 2400)
RSS_STRIDE = 25


def step_synth(a, r):
    wall, cpu, _ = timed([a.bipm, "--threads", str(a.threads), "synth", "--preset", "demo",
                          "--out", a.demo], os.path.join(a.out, "synth.log"))
    frames = len(os.listdir(os.path.join(a.demo, "stereo", "centre")))
    r["synth"] = {"frames": frames, "wall_s": wall, "cpu_s": cpu, "cpu_s_per_frame": cpu / frames,
                  "threads": a.threads}


def step_ipm(a, r):
    _, _, out = timed([a.bipm, "--threads", "1", "ipm", a.clip, "--calib", CALIB, "--bench"],
                      os.path.join(a.out, "ipm_bench.log"))
    line = next(l for l in out.splitlines() if l.startswith("bench:"))
    r["ipm"] = {
        "frames": number(r"bench: (\d+) frames", line, "frames"),
        "decode_ms": number(r"decode\+demosaic ([\d.]+) ms", line, "decode ms"),
        "aa_ipm_ms": number(r"anti-aliased IPM ([\d.]+) ms", line, "IPM ms"),
        "point_ipm_ms": number(r"point IPM ([\d.]+) ms", line, "point IPM ms"),
        "undistort_warp_ms": number(r"undistort\+warp ([\d.]+) ms", line, "undistort+warp ms"),
        "bench_line": line}
    work = os.path.join(a.out, "ipm_out")
    shutil.rmtree(work, ignore_errors=True)
    wall, _, _ = timed([a.bipm, "--threads", str(a.threads), "ipm", a.clip, "--calib", CALIB,
                        "--out", work, "--no-progress"], os.path.join(a.out, "ipm.log"))
    frames = len(os.listdir(os.path.join(work, "ipm")))
    r["ipm"].update({"command_frames": frames, "command_wall_s": wall,
                     "command_frames_per_s": frames / wall, "threads": a.threads})


def step_bench(a, r):
    work = os.path.join(a.out, "bench_work")
    shutil.rmtree(work, ignore_errors=True)
    _, _, out = timed([a.bipm, "bench", a.clip, "--calib", CALIB, "--work-dir", work,
                       "--bench-threads", "1", "2"], os.path.join(a.out, "bench.log"))
    open(os.path.join(a.out, "bench.md"), "w").write(out)
    rows, head = bench_rows(out)
    if "1" not in rows or "2" not in rows:
        sys.exit("speed: bipm bench printed no 1- and 2-thread rows; see bench.log")
    r["bench"] = {t: {k: float(v) for k, v in rows[t].items() if re.match(r"^[\d.]+$", v)}
                  for t in ("1", "2")}
    r["bench"]["columns"] = head


def bench_rows(out):
    """bipm bench's per-thread rows: {threads: {column: cell}} and the header."""
    head = next(cells for cells in table_rows(out, r"threads") if "labels/s" in cells)
    rows = {}
    for cells in table_rows(out, r"\d+$"):
        if len(cells) == len(head):
            rows[cells[0]] = dict(zip(head, cells))
    return rows, head


# The drive's phases that last a fraction of its duration (SynthDriveOptions,
# SynthLightingOptions): scaled so that a longer drive keeps their seconds.
TIMED_FRACTIONS = (("drive", "brake_start_fraction"), ("drive", "brake_fraction"),
                   ("drive", "stop_fraction"), ("drive", "accelerate_fraction"),
                   ("drive", "lane_change_start_fraction"), ("lighting", "sudden_change_fraction"))


def same_story_config(short_yaml, frames, out):
    """synth.yaml of a drive `frames` long whose story lasts as many seconds as
    short_yaml's: a stretched story has longer slow phases, hence larger label
    windows, and would not compare memory against length alone."""
    config = yaml.safe_load(open(short_yaml))
    ratio = config["drive"]["frames"] / float(frames)
    config["drive"]["frames"] = frames
    for section, key in TIMED_FRACTIONS:
        config[section][key] *= ratio
    # The longer cruise covers more road than the orthophoto's size cap
    # allows; the ground truth is not read by the bench.
    config["gt"]["orthophoto_resolution"] *= 2
    with open(out, "w") as f:
        yaml.safe_dump(config, f, sort_keys=False)


def step_rss(a, r):
    """Peak RSS against the traversal's length: bipm bench (1 thread, a label
    every RSS_STRIDE frames) on the demo preset at 600 frames and on a
    2,400-frame drive with the same story (same_story_config)."""
    r["rss"] = {"stride": RSS_STRIDE, "runs": [], "same_story": True}
    short_yaml = os.path.join(a.out, "rss_synth_%d.yaml" % RSS_FRAMES[0])
    for frames in RSS_FRAMES:
        trav = os.path.join(a.out, "rss_%d" % frames)
        work = os.path.join(a.out, "rss_work")
        shutil.rmtree(trav, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)
        if frames == RSS_FRAMES[0]:
            source = ["--preset", "demo", "--frames", str(frames)]
        else:
            config = os.path.join(a.out, "rss_synth_%d.yaml" % frames)
            same_story_config(short_yaml, frames, config)
            source = ["--config", config]
        timed([a.bipm, "--threads", str(a.threads), "synth"] + source + ["--supersample", "1", "--out", trav],
              os.path.join(a.out, "rss_synth_%d.log" % frames))
        if frames == RSS_FRAMES[0]:
            shutil.copyfile(os.path.join(trav, "synth.yaml"), short_yaml)
        _, _, out = timed([a.bipm, "bench", trav, "--calib", CALIB, "--work-dir", work, "--bench-threads", "1",
                           "--stride", str(RSS_STRIDE)], os.path.join(a.out, "rss_bench_%d.log" % frames))
        row = bench_rows(out)[0].get("1")
        if row is None:
            sys.exit("speed: bipm bench printed no 1-thread row; see rss_bench_%d.log" % frames)
        r["rss"]["runs"].append({"frames": frames, "labels": float(row["labels"]),
                                 "peak_rss_mib": float(row["peak RSS MiB"]),
                                 "cache_peak": float(row["cache peak frames"])})
        shutil.rmtree(trav, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)


def step_peer(a, r):
    work = os.path.join(a.out, "peer_work")
    shutil.rmtree(work, ignore_errors=True)
    _, _, out = timed([PY, os.path.join(REPO, "scripts", "bench", "sdk_peer.py"), a.clip, "--calib", CALIB,
                       "--bipm", a.bipm, "--work-dir", work, "--naive-labels", str(a.naive_labels)],
                      os.path.join(a.out, "peer.log"))
    open(os.path.join(a.out, "peer.md"), "w").write(out)
    rows = {cells[0]: cells for cells in table_rows(out, r"(bipm pairs|SDK peer)")
            if len(cells) >= 11}
    pick = {"latest": "bipm pairs --policy latest", "cached": "SDK peer, cached",
            "naive": "SDK peer, naive"}
    res = {}
    for key, prefix in pick.items():
        name = prefix if prefix in rows else next((n for n in rows if n.startswith(prefix)), None)
        if name is None:
            sys.exit("speed: the peer table has no row '%s'; see peer.log" % prefix)
        c = rows[name]
        res[key] = {"labels_per_s": float(c[5]), "x_naive_wall": float(c[6]),
                    "x_cached_wall": float(c[7]), "cpu_s": float(c[8]),
                    "x_naive_cpu": float(c[9]), "x_cached_cpu": float(c[10])}
    r["peer"] = res


def perturbed_calibration(path, out):
    """The demo's wrong start: the true plane + 0.15 m, +2 deg pitch, -2 deg roll."""
    text = open(path).read()
    block = text.index("\nroad_plane:")
    for key, delta in (("height", 0.15), ("pitch", math.radians(2.0)), ("roll", math.radians(-2.0))):
        m = re.compile(r"(\n  %s: )([-0-9.eE]+)" % key).search(text, block)
        text = text[:m.start(2)] + repr(float(m.group(2)) + delta) + text[m.end(2):]
    open(out, "w").write(text)


def step_calibrate(a, r):
    initial, refined = os.path.join(a.out, "initial.yaml"), os.path.join(a.out, "refined.yaml")
    perturbed_calibration(CALIB, initial)
    wall, cpu, _ = timed([a.bipm, "--threads", str(a.threads), "calibrate", a.demo, "--calib", initial,
                          "--out", refined], os.path.join(a.out, "calibrate.log"))
    got = yaml.safe_load(open(refined))["road_plane"]
    truth = yaml.safe_load(open(os.path.join(a.demo, "gt", "road_plane.yaml")))
    truth = truth.get("road_plane", truth)
    r["calibrate"] = {"wall_s": wall, "cpu_s": cpu, "threads": a.threads,
                      "height_error_mm": 1e3 * (got["height"] - truth["height"]),
                      "pitch_error_deg": math.degrees(got["pitch"] - truth["pitch"]),
                      "roll_error_deg": math.degrees(got["roll"] - truth["roll"])}


def step_eval(a, r):
    work = os.path.join(a.out, "eval_work")
    shutil.rmtree(work, ignore_errors=True)
    data, run = os.path.join(work, "data"), os.path.join(work, "run")
    gan = os.path.join(REPO, "scripts", "ist_gan")
    timed([PY, os.path.join(gan, "synthetic.py"), data, "--pairs", "16", "--scale", "4"],
          os.path.join(a.out, "eval_data.log"))
    timed([PY, os.path.join(gan, "train.py"), "--dataset", data, "--out", run, "--max-iters", "1",
           "--epochs", "1", "--decay-epochs", "0", "--lambda-vgg", "0", "--num-d", "1", "--ngf", "32"],
          os.path.join(a.out, "eval_train.log"))
    onnx = os.path.join(work, "ist.onnx")
    timed([PY, os.path.join(gan, "export_onnx.py"), "--checkpoint", os.path.join(run, "latest.pt"),
           "--out", onnx], os.path.join(a.out, "eval_export.log"))
    timed([a.bipm, "--threads", str(a.threads), "eval", "--model", onnx, "--dataset", data, "--split",
           "test", "--out", os.path.join(work, "eval")], os.path.join(a.out, "eval.log"))
    s = json.load(open(os.path.join(work, "eval", "summary.json")))
    r["eval"] = {"pairs": s["pairs"], "images_per_s": s["timing"]["images_per_second"],
                 "share_outside_network": s["timing"]["share_outside_network"], "threads": a.threads}


def markdown(r):
    L = ["| measure | figure |", "|---|---|"]
    if "synth" in r:
        s = r["synth"]
        L.append("| `bipm synth --preset demo`, %d frames 1280x960, supersample 2, %d threads | %.1f s wall, "
                 "%.0f CPU-s (%.2f CPU-s per frame) |" % (s["frames"], s["threads"], s["wall_s"], s["cpu_s"],
                                                          s["cpu_s_per_frame"]))
    if "ipm" in r:
        p = r["ipm"]
        L.append("| `bipm ipm --bench`, 1280x960 -> 512x256, 1 thread, per frame | decode+demosaic %.1f ms, "
                 "anti-aliased IPM %.1f ms, point IPM %.1f ms, undistort+warp %.1f ms |"
                 % (p["decode_ms"], p["aa_ipm_ms"], p["point_ipm_ms"], p["undistort_warp_ms"]))
        L.append("| `bipm ipm`, whole command, %d frames, %d threads | %.1f frames/s |"
                 % (p["command_frames"], p["threads"], p["command_frames_per_s"]))
    if "bench" in r:
        for t in ("1", "2"):
            b = r["bench"][t]
            L.append("| `bipm bench`, %d frames, policy latest, 5 outputs, %s thread%s | %.2f labels/s; "
                     "%.1fx the decode floor, %.1fx the I/O floor; peak RSS %.0f MiB |"
                     % (b["frames"], t, "" if t == "1" else "s", b["labels/s"], b["x decode floor"],
                        b["x io floor"], b["peak RSS MiB"]))
        L.append("| `bipm bench`, 1 -> 2 threads | %.2fx |" % (r["bench"]["2"]["labels/s"] /
                                                             r["bench"]["1"]["labels/s"]))
    if "rss" in r:
        runs = r["rss"]["runs"]
        L.append("| `bipm bench`, policy latest, 1 thread, a label every %d frames: peak RSS on the demo at %s "
                 "frames (the same story in seconds) | %s MiB (cache peak %s frames) |"
                 % (r["rss"]["stride"], " and ".join("%d" % x["frames"] for x in runs),
                    " and ".join("%.0f" % x["peak_rss_mib"] for x in runs),
                    " and ".join("%.0f" % x.get("cache_peak", 0) for x in runs)))
    if "peer" in r:
        p = r["peer"]
        L.append("| bipm pairs --policy latest (1 thread) vs an SDK-style builder (`sdk_peer.py`) | "
                 "%.1fx the naive peer, %.2fx the cached peer (CPU time; wall %.1fx, %.2fx) |"
                 % (p["latest"]["x_naive_cpu"], p["latest"]["x_cached_cpu"], p["latest"]["x_naive_wall"],
                    p["latest"]["x_cached_wall"]))
    if "calibrate" in r:
        c = r["calibrate"]
        L.append("| `bipm calibrate`, demo, from 0.15 m / 2 deg / 2 deg off, %d threads | %.1f s wall, "
                 "%.1f CPU-s; errors %+.1f mm, %+.3f deg pitch, %+.3f deg roll |"
                 % (c["threads"], c["wall_s"], c["cpu_s"], c["height_error_mm"], c["pitch_error_deg"],
                    c["roll_error_deg"]))
    if "eval" in r:
        e = r["eval"]
        L.append("| `bipm eval`, full-size generator (ngf 32, 256x256 -> 256x128), %d pairs, %d threads | "
                 "%.2f images/s, %.1f %% of the time outside the network |"
                 % (e["pairs"], e["threads"], e["images_per_s"], 100 * e["share_outside_network"]))
    return "\n".join(L) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bipm", default=os.path.join(REPO, "build", "apps", "bipm"))
    ap.add_argument("--out", required=True, help="work and report directory")
    ap.add_argument("--threads", type=int, default=2, help="threads of the multi-threaded steps")
    ap.add_argument("--only", default=",".join(STEPS), help="comma-separated steps (%s)" % ",".join(STEPS))
    ap.add_argument("--frames", type=int, default=96, help="frames of the clip for ipm, bench and peer")
    ap.add_argument("--naive-labels", type=int, default=2, help="labels the naive peer builds (extrapolated)")
    a = ap.parse_args()
    a.bipm = os.path.abspath(a.bipm)
    a.out = os.path.abspath(a.out)
    os.makedirs(a.out, exist_ok=True)
    steps = a.only.split(",")
    for s in steps:
        if s not in STEPS:
            sys.exit("speed: no step '%s' (%s)" % (s, ",".join(STEPS)))
    a.demo, a.clip = os.path.join(a.out, "demo"), os.path.join(a.out, "clip")
    path = os.path.join(a.out, "speed.json")
    r = json.load(open(path)) if os.path.exists(path) else {}
    r["load_average_start"] = os.getloadavg()
    if ("calibrate" in steps) and "synth" not in steps and not os.path.isdir(a.demo):
        steps.insert(0, "synth")
    if any(s in steps for s in ("ipm", "bench", "peer")) and not os.path.isdir(a.clip):
        log("clip: bipm synth --preset demo --frames %d --supersample 1" % a.frames)
        timed([a.bipm, "--threads", str(a.threads), "synth", "--preset", "demo", "--frames", str(a.frames),
               "--supersample", "1", "--out", a.clip], os.path.join(a.out, "clip.log"))
    for s in STEPS:
        if s in steps:
            if s == "synth":
                shutil.rmtree(a.demo, ignore_errors=True)
            log(s)
            globals()["step_" + s](a, r)
            with open(path + ".tmp", "w") as f:
                json.dump(r, f, indent=1, sort_keys=True)
            os.replace(path + ".tmp", path)
    r["load_average_end"] = os.getloadavg()
    with open(path, "w") as f:
        json.dump(r, f, indent=1, sort_keys=True)
    text = markdown(r)
    open(os.path.join(a.out, "speed.md"), "w").write(text)
    print(text, end="")


if __name__ == "__main__":
    main()
