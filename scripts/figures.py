#!/usr/bin/python3
"""Blocks of measured figures for the README and docs (issue 19, item 8).

    figures.py block NAME RUN_DIR        print the block of job NAME from its run
    figures.py update BLOCK_DIR FILE...  rewrite the marked blocks of FILEs

scripts/figures.sh runs the jobs (the benchmark scripts and the demo) and
calls this. A marked block in a Markdown file is

    <!-- figures:NAME -->
    ...                       (replaced by BLOCK_DIR/NAME.md)
    <!-- /figures:NAME -->

Every block starts with the commit, machine and command it was measured
with. A block whose file is missing is left as it is (that job did not run).
Blocks are built from the scripts' own reports (label_quality.md of
scripts/bench/label_quality.sh, summary.json of scripts/demo.sh, speed.json
and the reports of scripts/bench/speed.py), never typed in.
"""
import datetime
import glob
import json
import os
import platform
import re
import subprocess
import sys

REPO = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def provenance(command):
    commit = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], stdout=subprocess.PIPE,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--untracked-files=no"],
                           stdout=subprocess.PIPE, text=True).stdout.strip()
    return "*Measured by `%s` at %s%s on %s (%d cores), %s.*" % (
        command, commit, " (uncommitted changes)" if dirty else "", platform.node() or "?", os.cpu_count() or 0,
        datetime.datetime.utcnow().strftime("%Y-%m-%d %H:%M UTC"))


def report_sections(path):
    """label_quality.md -> {(res, variant): {method: [cells...]}} from each
    section's first table, and the target-check lines."""
    sections, checks, key, in_table = {}, [], None, False
    for line in open(path):
        m = re.match(r"^## (\d+x\d+), (\w+)\s*$", line)
        if m:
            key, in_table = (m.group(1), m.group(2)), False
            sections[key] = {}
            continue
        if re.match(r"^(PASS|FAIL|n/a)\b", line):
            checks.append(line.rstrip())
        if key is None or line.startswith("## "):
            key = None if line.startswith("## ") else key
            continue
        if line.startswith("| method"):
            if sections[key]:
                key = None  # only the first table of a section
                continue
            in_table = True
            continue
        if in_table and line.startswith("|---"):
            continue
        if in_table and line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            sections[key][cells[0]] = cells[1:]
        elif in_table:
            in_table = False
    return sections, checks


def first_number(cell):
    m = re.match(r"^\s*([-+]?\d+(?:\.\d+)?)", cell)
    return float(m.group(1)) if m else float("nan")


def lq_summary(run_dir, command):
    """Default labels against the plain stitcher, far and near band, per
    traversal set; the policies; the object-cell checks."""
    sections, checks = report_sections(os.path.join(run_dir, "label_quality.md"))
    out = [provenance(command), "",
           "| traversals | method | near band dB | far band dB | Δ near vs plain stitcher | Δ far vs plain stitcher |",
           "|---|---|---|---|---|---|"]
    for (res, variant), rows in sections.items():
        plain = rows.get("plain stitcher")
        for method in ["plain IPM", "bipm ipm", "plain stitcher"] + sorted(m for m in rows if m.startswith("bipm pairs")):
            r = rows.get(method)
            if r is None:
                continue
            near, far = first_number(r[0]), first_number(r[3])
            d = ("%+.2f | %+.2f" % (near - first_number(plain[0]), far - first_number(plain[3]))
                 if plain and method.startswith("bipm pairs") else " | ")
            out.append("| %s %s | %s | %.2f | %.2f | %s |" % (res, variant, method, near, far, d))
    # The checks the table does not show already (the per-row band and
    # coverage checks are in the verbatim report).
    checks = [c for c in checks if not re.search(r"\] bipm pairs [\w-]+: (far band|coverage)", c)]
    out.append("")
    out += ["```"] + checks + ["```"]
    return "\n".join(out) + "\n"


def lq_verbatim(run_dir, command):
    text = open(os.path.join(run_dir, "label_quality.md")).read()
    text = re.sub(r"^# .*\n", "", text, count=1)  # the report's own title
    text = re.sub(r"^## ", "#### ", text, flags=re.M)
    return provenance(command) + "\n\n" + text.strip() + "\n"


def band_means(run_dir):
    """{"<res> <variant>": {method: [band PSNR...]}}, unrounded, from the
    report's label_quality.yaml ({} for reports that predate them)."""
    path = os.path.join(run_dir, "label_quality.yaml")
    if not os.path.exists(path):
        return {}
    import yaml
    return (yaml.safe_load(open(path)) or {}).get("band_psnr", {}) or {}


def window(run_dir, command):
    """Each bipm pairs row against the unlimited window, per far edge (the
    runs under run_dir/fe<metres>), with the report's own check."""
    out = [provenance(command), "",
           "| far edge | traversals | run | minus unlimited, per band (dB) | check |", "|---|---|---|---|---|"]
    for d in sorted(glob.glob(os.path.join(run_dir, "fe*")), key=lambda p: float(p.rsplit("fe", 1)[1])):
        sections, checks = report_sections(os.path.join(d, "label_quality.md"))
        verdict = {}
        for c in checks:
            m = re.match(r"^(\w+)\s+\[(.*?)\] default window within 0.1 dB", c)
            if m:
                verdict[m.group(2)] = m.group(1)
        exact = band_means(d)
        for (res, variant), rows in sections.items():
            unlimited = rows.get("bipm pairs window-unlimited")
            if unlimited is None:
                continue
            means = exact.get("%s %s" % (res, variant), {})
            for method in sorted(m for m in rows if m.startswith("bipm pairs") and m != "bipm pairs window-unlimited"):
                if method in means and "bipm pairs window-unlimited" in means:
                    # The report's unrounded means, as its own check line differences them.
                    deltas = [x - y for x, y in zip(means[method], means["bipm pairs window-unlimited"])]
                else:  # an older report: its tables' rounded means
                    deltas = [first_number(rows[method][k]) - first_number(unlimited[k]) for k in range(4)]
                diff = ", ".join("%+.2f" % x for x in deltas)
                check = verdict.get("%s %s" % (res, variant), "") if method == "bipm pairs default" else ""
                out.append("| %s m | %s %s | %s | %s | %s |" % (d.rsplit("fe", 1)[1], res, variant,
                                                            method[len("bipm pairs "):], diff, check))
    return "\n".join(out) + "\n"


def demo(run_dir, command):
    """The demo's test split, from eval/summary.json: the band the README
    quotes (the fourth of four, 23-30 m on the demo grid) and the whole grid;
    beside it the same labels on VO alone (vo/eval, figures.sh's demo job)."""
    s = json.load(open(os.path.join(run_dir, "eval", "summary.json")))
    vo_path = os.path.join(run_dir, "vo", "eval", "summary.json")
    vo = json.load(open(vo_path)) if os.path.exists(vo_path) else None
    k = 3
    wall = open(os.path.join(run_dir, "wall_seconds")).read().strip()

    def band(summary, key):
        v = summary["bands"].get(key)
        return v[k] if v and len(v) > k and v[k] is not None else float("nan")

    def grid(summary, key):
        return summary["aggregate"].get(key, float("nan"))
    # Columns: the demo's labels (--poses refined), the same on VO alone, the IPM.
    cols = [s] + ([vo] if vo else [])
    head = "| measure (demo, %d test pairs) | stitched label (refined VO) |" % s["pairs"]
    head += " stitched label (VO alone) |" if vo else ""
    out = [provenance(command), "", head + " homography IPM |", "|---|" + "---|" * (len(cols) + 1)]
    rng = "%g-%g m" % (s["bands"]["near_m"][k], s["bands"]["far_m"][k])

    def row(name, values, digits=2):
        return "| %s | %s |" % (name, " | ".join(fmt(v, digits) for v in values))
    out.append(row("road-marking recall vs ground truth, " + rng,
                   [band(c, "label.marking_recall") for c in cols] + [band(s, "ipm.marking_recall")]))
    out.append(row("sharpness (gradient energy), " + rng,
                   [band(c, "label.sharpness") for c in cols] + [band(s, "ipm.sharpness")], 0))
    out.append(row("PSNR vs ground truth, %s, dB" % rng,
                   [band(c, "label.psnr") for c in cols] + [band(s, "ipm.psnr")]))
    out.append(row("PSNR vs ground truth over the grid, dB",
                   [grid(c, "label_vs_gt.psnr") for c in cols] + [grid(s, "ipm_vs_gt.psnr")]))
    out.append("")
    out.append("Whole demo, `scripts/demo.sh` with the build already configured: %s s wall." % wall)
    steps = demo_steps(os.path.join(os.path.dirname(run_dir.rstrip("/")), "demo.log"))
    if steps:
        out.append("Its timed steps: %s." % ", ".join("%s %.0f s" % s for s in steps))
    return "\n".join(out) + "\n"


def demo_steps(log):
    """(step, seconds) of every `time`d command of demo.sh, from its log."""
    if not os.path.exists(log):
        return []
    names = {"bipm synth": "synth", "bipm calibrate": "calibrate", "bipm pairs": "pairs",
             "train a tiny": "training smoke run", "bipm eval": "eval"}
    steps, step = [], None
    for line in open(log):
        if line.startswith("=== "):
            step = next((v for k, v in names.items() if line[4:].startswith(k)), None)
        m = re.match(r"^real\s+(\d+)m([\d.]+)s", line)
        if m and step:
            steps.append((step, 60 * int(m.group(1)) + float(m.group(2))))
            step = None
    return steps


def speed(run_dir, command):
    """The speed table of scripts/bench/speed.py (speed.md), with the load the
    machine had (the times are only as quiet as the machine was)."""
    r = json.load(open(os.path.join(run_dir, "speed.json")))
    load = "load average %.1f at the start, %.1f at the end (1 min)" % (
        r["load_average_start"][0], r["load_average_end"][0])
    return "%s\n\n%s\n\n%s.\n" % (provenance(command), open(os.path.join(run_dir, "speed.md")).read().strip(),
                                   load[0].upper() + load[1:])


def speed_bench(run_dir, command):
    """bipm bench's report verbatim, then issue 17's targets checked from it."""
    speed = json.load(open(os.path.join(run_dir, "speed.json")))
    r = speed["bench"]
    text = open(os.path.join(run_dir, "bench.md")).read().strip()
    steps, per_label = {}, {"1": {}, "2": {}}
    not_steps = ("floor", "io floor", "...", "sum", "whole", "workers outside", "before the workers",
                 "after the workers")
    for line in text.splitlines():  # the step table: | threads | step | ms | x floor |
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 4 or cells[0] not in per_label:
            continue
        try:
            per_label[cells[0]][cells[1]] = float(cells[2])
        except ValueError:
            continue
        if cells[0] == "1" and not cells[1].startswith(not_steps):
            steps[cells[1]] = float(cells[3])
    worst = max(steps, key=steps.get)
    scaling = r["2"]["labels/s"] / r["1"]["labels/s"]

    def check(value, limit, below=True):
        ok = value <= limit if below else value >= limit
        return "met" if ok else "missed by %.2f" % abs(value - limit)
    out = [provenance(command), "", text, "", "Targets (issue 17, item 5), policy latest, 1 thread:", "",
           "| target | measured | |", "|---|---|---|",
           "| whole run vs the I/O floor <= 1.5x | %.2fx | %s |" % (r["1"]["x io floor"],
                                                              check(r["1"]["x io floor"], 1.5)),
           "| whole run vs the decode floor <= 4x | %.2fx | %s |" % (r["1"]["x decode floor"],
                                                                 check(r["1"]["x decode floor"], 4.0)),
           "| 1 -> 2 threads >= 1.85x | %.2fx | %s |" % (scaling, check(scaling, 1.85, below=False))]
    if "rss" in speed:  # the same peak RSS whatever the traversal's length (within 5 %)
        short, long_ = speed["rss"]["runs"][0], speed["rss"]["runs"][-1]
        growth = long_["peak_rss_mib"] / short["peak_rss_mib"] - 1
        story = " (same story in seconds)" if speed["rss"].get("same_story") else ""
        cache = ("; cache peak %.0f vs %.0f frames" % (short["cache_peak"], long_["cache_peak"])
                 if "cache_peak" in short else "")
        out.append("| peak RSS, %d- vs %d-frame traversal%s, the same (within 5 %%) | %.0f vs %.0f MiB (%+.1f %%)%s | %s |"
                   % (short["frames"], long_["frames"], story, short["peak_rss_mib"], long_["peak_rss_mib"],
                      100 * growth, cache,
                      "met" if abs(growth) <= 0.05 else "missed by %.1f %%" % (100 * abs(growth) - 5)))
    out += ["", "The step that holds it: `%s`, %.2f decode floors per label of the run's %.2f."
           % (worst, steps[worst], r["1"]["x decode floor"])]
    out += scaling_loss(per_label)
    return "\n".join(out) + "\n"


def scaling_loss(per_label):
    """Where 2 threads lose against 1: worker-ms per label more at 2 threads, by part of the run."""
    one, two = per_label["1"], per_label["2"]
    parts = [("the steps", "sum of the steps"),
             ("the workers outside the steps", "workers outside the steps (build wall x threads - sum)"),
             ("the serial part before the workers", "before the workers: plan, decisions (wall x threads)"),
             ("the serial part after them", "after the workers: manifests, dataset.yaml (wall x threads)")]
    if not all(key in one and key in two for _, key in parts):
        return []  # a report from before the run's parts were printed
    rows = ["| %s | %.1f | %.1f | %+.1f |" % (name, one[key], two[key], two[key] - one[key])
            for name, key in parts]
    return ["", "1 -> 2 threads: worker-ms per label at 1 and at 2 threads (what 2 threads add is what "
            "holds the scaling):", "", "| part of the run | 1 thread | 2 threads | 2 - 1 |", "|---|---|---|---|"] + rows


def verbatim(name):
    """A report of speed.py (bench.md, peer.md) as it was printed."""
    def block(run_dir, command):
        return provenance(command) + "\n\n" + open(os.path.join(run_dir, name)).read().strip() + "\n"
    return block


def vo_refine(run_dir, command):
    """The tables of scripts/bench/vo_refine.py (one report per resolution,
    <res>.md) as one table, and issue 16's targets checked from it."""
    header, rows = None, []
    for path in sorted(glob.glob(os.path.join(run_dir, "*.md")), key=lambda p: int(os.path.basename(p).split("x")[0])):
        for line in open(path):
            if line.startswith("| res "):
                header = line.rstrip()
            elif re.match(r"^\| \d+x\d+ \|", line):
                rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    out = [provenance(command), "", header, "|" + "---|" * (header.count("|") - 1)]
    out += ["| " + " | ".join(r) + " |" for r in rows]

    def cell(res, row, k):
        r = next((r for r in rows if r[0] == res and r[1] == row), None)
        return r[k] if r else ""

    def delta(res, row, k):  # mean difference to exact vo, "31.88 (-0.32 / -0.52)" -> -0.32
        m = re.search(r"\(([-+]?[\d.]+) /", cell(res, row, k))
        return float(m.group(1)) if m else float("nan")

    def ratio(res, row):
        m = re.match(r"([\d.]+) / ([\d.]+)", cell(res, row, 11))
        return float(m.group(1)) / float(m.group(2)) if m and float(m.group(2)) > 0 else float("nan")

    res_list = sorted({r[0] for r in rows}, key=lambda x: int(x.split("x")[0]))
    both = lambda f: " / ".join(f(res) for res in res_list)  # noqa: E731

    def verdict(values, limit):
        misses = [limit - v for v in values if v < limit]
        return "met" if not misses else "missed by " + " / ".join("%.2f" % m for m in misses)
    out += ["", "Targets (issue 16, item 5), %s:" % " / ".join(res_list), "",
            "| target | measured | |", "|---|---|---|"]
    for level in ("realistic", "strong"):
        far = [delta(res, level + " refined", 6) for res in res_list]
        near = [delta(res, level + " refined", 3) for res in res_list]
        out.append("| %s VO, refined: far band within 0.5 dB of exact VO | %s dB | %s |" % (
            level, " / ".join("%+.2f" % v for v in far), verdict(far, -0.5)))
        out.append("| %s VO, refined: near band within 0.3 dB | %s dB | %s |" % (
            level, " / ".join("%+.2f" % v for v in near), verdict(near, -0.3)))
    exact = [[delta(res, "exact refined", k) for k in range(3, 7)] for res in res_list]
    out.append("| exact VO: refined loses at most 0.1 dB per band | %s | %s |" % (
        "; ".join(" / ".join("%+.2f" % v for v in e) for e in exact),
        verdict([min(e) for e in exact], -0.1)))
    below = [cell(res, "glitch refined", 7) + " of " + cell(res, "glitch refined", 2) for res in res_list]
    ok = all(cell(res, "glitch refined", 7) == "0" for res in res_list)
    out.append("| glitch: no label below its IPM in any band | %s | %s |" % (" / ".join(below), "met" if ok else "missed"))
    ratios = [ratio(res, row) for res in res_list for row in ("exact refined", "realistic refined",
                                                               "strong refined", "glitch refined")]
    ratios = [r for r in ratios if r == r]
    out.append("| refinement time <= the label builder's per label | %.1f-%.1fx | %s |" % (
        min(ratios), max(ratios), "met" if max(ratios) <= 1.0 else "missed"))
    return "\n".join(out) + "\n"


def fmt(v, digits=2):
    return "n/a" if v != v else ("%.*f" % (digits, v))


JOBS = {"label-quality": lq_summary, "label-quality-report": lq_verbatim, "traffic": lq_summary,
        "traffic-report": lq_verbatim, "window": window, "demo": demo, "speed": speed,
        "speed-bench": speed_bench, "speed-peer": verbatim("peer.md"), "vo-refine": vo_refine}


def update(block_dir, files):
    for path in files:
        text = open(path).read()

        def repl(m):
            name = m.group(1)
            block = os.path.join(block_dir, name + ".md")
            if not os.path.exists(block):
                return m.group(0)
            return "<!-- figures:%s -->\n%s<!-- /figures:%s -->" % (name, open(block).read(), name)
        new = re.sub(r"<!-- figures:([\w-]+) -->\n.*?<!-- /figures:\1 -->", repl, text, flags=re.S)
        if new != text:
            with open(path, "w") as f:
                f.write(new)
            print("figures: rewrote", path, file=sys.stderr)


def main():
    if len(sys.argv) >= 4 and sys.argv[1] == "block":
        name, run_dir = sys.argv[2], sys.argv[3]
        command = os.environ.get("FIGURES_COMMAND", "scripts/figures.sh --only %s" % name.split("-report")[0])
        sys.stdout.write(JOBS[name](run_dir, command))
        return 0
    if len(sys.argv) >= 3 and sys.argv[1] == "update":
        update(sys.argv[2], sys.argv[3:])
        return 0
    sys.exit(__doc__)


if __name__ == "__main__":
    sys.exit(main())
