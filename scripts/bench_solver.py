#!/usr/bin/env python3
"""Benchmark gsgtrack-graph against GTSAM on g2o pose graphs, in one run.

For every *.g2o in DIR: GTSAM's LM (scripts/gtsam_g2o.py through
$GSGTRACK_PYTHON) and `gsgtrack solve-g2o` with the same prior and
defaults, both pinned to one core (taskset -c 0); then ours on all cores
and ours with --init chordal. Runs are interleaved and repeated; each time
is the median of the repeats, optimisation only (parsing excluded). Prints
a Markdown table; ratio = ours / GTSAM (single-threaded both).

Usage: bench_solver.py --gsgtrack BIN [--dir DIR] [--repeat N] [--only NAME,...]
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_json(cmd):
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"failed: {' '.join(map(str, cmd))}\n{out.stderr}")
    return json.loads(out.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gsgtrack", required=True)
    ap.add_argument("--dir", default=str(ROOT / "crates" / "graph" / "tests" / "fixtures"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="")
    args = ap.parse_args()
    python = os.environ.get("GSGTRACK_PYTHON") or sys.exit("GSGTRACK_PYTHON is not set")
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    if not pin:
        print("warning: taskset not found; single-thread runs are not pinned", file=sys.stderr)
    files = sorted(Path(args.dir).glob("*.g2o"), key=lambda p: p.stat().st_size)
    if args.only:
        wanted = set(args.only.split(","))
        files = [f for f in files if f.stem in wanted]
    if not files:
        sys.exit(f"no .g2o files in {args.dir}")
    ncpu = os.cpu_count() or 1
    rows = []
    for f in files:
        g, o1, on, oc = [], [], [], []
        for _ in range(args.repeat):
            g.append(run_json(pin + [python, str(ROOT / "scripts" / "gtsam_g2o.py"), str(f)]))
            o1.append(run_json(pin + [args.gsgtrack, "solve-g2o", str(f), "--threads", "1", "--json"]))
            on.append(run_json([args.gsgtrack, "solve-g2o", str(f), "--threads", str(ncpu), "--json"]))
            oc.append(run_json(pin + [args.gsgtrack, "solve-g2o", str(f), "--threads", "1", "--init", "chordal", "--json"]))
        med = lambda runs: statistics.median(r["solve_seconds"] for r in runs)
        row = {
            "dataset": f.stem,
            "gtsam_final": g[0]["final_error"],
            "ours_final": o1[0]["final_error"],
            "gtsam_iters": g[0]["iterations"],
            "ours_iters": o1[0]["iterations"],
            "gtsam_s": med(g),
            "ours_s": med(o1),
            "ours_mt_s": med(on),
            "chordal_final": oc[0]["final_error"],
            "chordal_s": med(oc),
        }
        row["rel_diff"] = abs(row["ours_final"] - row["gtsam_final"]) / abs(row["gtsam_final"])
        row["ratio"] = row["ours_s"] / row["gtsam_s"]
        rows.append(row)
        print(f"{f.stem}: done", file=sys.stderr)
    print(f"GTSAM {g[0]['gtsam_version']} (Python wheel) vs gsgtrack solve-g2o, LM with GTSAM's defaults; "
          f"median of {args.repeat} runs; single-threaded runs pinned to one core; MT = {ncpu} threads.\n")
    print("| dataset | GTSAM final | ours final | rel. diff | iters (GTSAM/ours) | GTSAM s | ours s | ratio | ours MT s | chordal-init final | chordal s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['dataset']} | {r['gtsam_final']:.9g} | {r['ours_final']:.9g} | {r['rel_diff']:.1e} | "
              f"{r['gtsam_iters']}/{r['ours_iters']} | {r['gtsam_s']:.4f} | {r['ours_s']:.4f} | {r['ratio']:.2f} | "
              f"{r['ours_mt_s']:.4f} | {r['chordal_final']:.9g} | {r['chordal_s']:.4f} |")


if __name__ == "__main__":
    main()
