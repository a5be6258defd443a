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
    return "\n".join(out) + "\n"


def speed(run_dir, command):
    """The speed table of scripts/bench/speed.py (speed.md), with the load the
    machine had (the times are only as quiet as the machine was)."""
    r = json.load(open(os.path.join(run_dir, "speed.json")))
    load = "load average %.1f at the start, %.1f at the end (1 min)" % (
        r["load_average_start"][0], r["load_average_end"][0])
    return "%s\n\n%s\n%s.\n" % (provenance(command), open(os.path.join(run_dir, "speed.md")).read().strip(),
                                   load[0].upper() + load[1:])


def verbatim(name):
    """A report of speed.py (bench.md, peer.md) as it was printed."""
    def block(run_dir, command):
        return provenance(command) + "\n\n" + open(os.path.join(run_dir, name)).read().strip() + "\n"
    return block


def fmt(v, digits=2):
    return "n/a" if v != v else ("%.*f" % (digits, v))


JOBS = {"label-quality": lq_summary, "label-quality-report": lq_verbatim, "traffic": lq_summary,
        "traffic-report": lq_verbatim, "window": window, "demo": demo, "speed": speed,
        "speed-bench": verbatim("bench.md"), "speed-peer": verbatim("peer.md")}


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
