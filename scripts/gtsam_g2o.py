#!/usr/bin/env python3
"""Solve a g2o pose graph with GTSAM, the reference for gsgtrack-graph.

Set-up as GTSAM's g2o examples: gtsam.readG2o, one PriorFactor on the
smallest key at its initial value (variances [1e-6]*3 + [1e-4]*3 for Pose3,
rotation first as GTSAM orders it; [1e-6, 1e-6, 1e-8] for Pose2), then
LevenbergMarquardtOptimizer or GaussNewtonOptimizer with default parameters.

Prints one JSON object: initial_error, final_error, iterations,
solve_seconds (optimiser construction and optimize(), parsing excluded), factors, poses,
gtsam_version, and with --per-factor the error of every factor at the
initial and at the final values (file order, the prior last). With
--robust huber:K|cauchy:K|tukey:K every between factor's noise is wrapped
in that M-estimator.

Usage: gtsam_g2o.py FILE [--optimizer lm|gn] [--per-factor] [--robust KIND:K]
"""
import argparse
import importlib.metadata
import json
import sys
import time

import gtsam
import numpy as np


def robust_wrap(graph, spec):
    kind, k = spec.split(":")
    k = float(k)
    est = {"huber": gtsam.noiseModel.mEstimator.Huber,
           "cauchy": gtsam.noiseModel.mEstimator.Cauchy,
           "tukey": gtsam.noiseModel.mEstimator.Tukey}[kind].Create(k)
    out = gtsam.NonlinearFactorGraph()
    for i in range(graph.size()):
        f = graph.at(i)
        noise = gtsam.noiseModel.Robust.Create(est, f.noiseModel())
        if isinstance(f, gtsam.BetweenFactorPose3):
            out.add(gtsam.BetweenFactorPose3(f.keys()[0], f.keys()[1], f.measured(), noise))
        else:
            out.add(gtsam.BetweenFactorPose2(f.keys()[0], f.keys()[1], f.measured(), noise))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--optimizer", choices=["lm", "gn"], default="lm")
    ap.add_argument("--per-factor", action="store_true")
    ap.add_argument("--robust")
    args = ap.parse_args()

    with open(args.file) as f:
        is3d = any(line.startswith("VERTEX_SE3") for line in f)
    graph, initial = gtsam.readG2o(args.file, is3d)
    if args.robust:
        graph = robust_wrap(graph, args.robust)
    key = min(initial.keys())
    if is3d:
        noise = gtsam.noiseModel.Diagonal.Variances(np.array([1e-6] * 3 + [1e-4] * 3))
        graph.add(gtsam.PriorFactorPose3(key, initial.atPose3(key), noise))
    else:
        noise = gtsam.noiseModel.Diagonal.Variances(np.array([1e-6, 1e-6, 1e-8]))
        graph.add(gtsam.PriorFactorPose2(key, initial.atPose2(key), noise))

    initial_error = graph.error(initial)
    # The optimiser's constructor computes the ordering and the initial
    # error: part of the optimisation, so it is inside the timed region.
    t0 = time.perf_counter()
    if args.optimizer == "lm":
        opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams())
    else:
        opt = gtsam.GaussNewtonOptimizer(graph, initial, gtsam.GaussNewtonParams())
    result = opt.optimize()
    seconds = time.perf_counter() - t0
    out = {
        "file": args.file,
        "optimizer": args.optimizer,
        "gtsam_version": importlib.metadata.version("gtsam"),
        "poses": int(initial.size()),
        "factors": int(graph.size()),
        "initial_error": initial_error,
        "final_error": graph.error(result),
        "iterations": int(opt.iterations()),
        "solve_seconds": seconds,
    }
    if args.per_factor:
        out["initial_factor_errors"] = [graph.at(i).error(initial) for i in range(graph.size())]
        out["final_factor_errors"] = [graph.at(i).error(result) for i in range(graph.size())]
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
