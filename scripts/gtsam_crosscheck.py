#!/usr/bin/env python3
"""Fresh random reference cases for gsgtrack-lie, computed by GTSAM.

Prints one JSON document to stdout in the format of
tests/fixtures/gtsam/lie_gtsam.json (Rot3, Pose3, Similarity3) plus
Pose2 keys (pose2_xi, pose2_exp, pose2_log, pose2_adjoint,
pose2_exp_derivative, pose2_log_derivative). The Rust test
tests/gtsam/lie.rs (the cross-check suite) runs it through $GSGTRACK_PYTHON and checks
every case.

GTSAM's tangent order: Rot3 [w]; Pose3 [w, v]; Similarity3 [w, v, lambda];
Pose2 [x, y, theta]. ExpmapDerivative is the right Jacobian,
LogmapDerivative its inverse at Logmap(T); AdjointMap: T Exp(d) = Exp(Ad d) T.

Usage: gtsam_crosscheck.py [--seed S] [--n N]
"""
import argparse
import importlib.metadata
import json
import sys

import numpy as np
import gtsam


def rotation_vector(rng, kind):
    """Angle regimes: tiny (1e-9..1e-6), near pi (within 1e-6), generic."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    if kind == 0:
        return axis * 10 ** rng.uniform(-9, -6)
    if kind == 1:
        return axis * (np.pi - 10 ** rng.uniform(-8, -6))
    return axis * rng.uniform(0.0, np.pi - 1e-3)


def case(rng, k):
    kind = k % 3
    w = rotation_vector(rng, kind)
    small = kind == 0
    v = rng.normal(size=3) * (1e-7 if small else 1.0)
    lam = float(rng.normal(0, 0.5)) * (1e-7 if small else 1.0)
    xi = np.concatenate([w, v])
    xi2 = np.concatenate([rotation_vector(rng, 2), rng.normal(size=3)])
    p = rng.normal(size=3)
    R = gtsam.Rot3.Expmap(w)
    T = gtsam.Pose3.Expmap(xi)
    T2 = gtsam.Pose3.Expmap(xi2)
    S = gtsam.Similarity3.Expmap(np.concatenate([w, v, [lam]]))
    theta2 = float(np.linalg.norm(w)) * (1 if rng.random() < 0.5 else -1)
    x2 = np.array([v[0], v[1], theta2])
    P2 = gtsam.Pose2.Expmap(x2)
    return {
        "w": w.tolist(), "v": v.tolist(), "lambda": lam,
        "xi_wv": xi.tolist(), "xi2_wv": xi2.tolist(), "point": p.tolist(),
        "rot3_exp": R.matrix().tolist(),
        "rot3_log": gtsam.Rot3.Logmap(R).tolist(),
        "rot3_exp_derivative": gtsam.Rot3.ExpmapDerivative(w).tolist(),
        "rot3_log_derivative": gtsam.Rot3.LogmapDerivative(w).tolist(),
        "pose3_exp": T.matrix().tolist(),
        "pose3_log": gtsam.Pose3.Logmap(T).tolist(),
        "pose3_exp_derivative": gtsam.Pose3.ExpmapDerivative(xi).tolist(),
        "pose3_log_derivative": gtsam.Pose3.LogmapDerivative(T).tolist(),
        "pose3_adjoint": T.AdjointMap().tolist(),
        "pose3_inverse": T.inverse().matrix().tolist(),
        "pose3_compose_T_T2": T.compose(T2).matrix().tolist(),
        "pose3_between_T_T2": T.between(T2).matrix().tolist(),
        "pose3_transform_from": T.transformFrom(p).tolist(),
        "pose3_transform_to": T.transformTo(p).tolist(),
        "sim3_exp": S.matrix().tolist(),
        "sim3_log": gtsam.Similarity3.Logmap(S).tolist(),
        "sim3_transform_from": S.transformFrom(p).tolist(),
        "pose2_xi": x2.tolist(),
        "pose2_exp": P2.matrix().tolist(),
        "pose2_log": gtsam.Pose2.Logmap(P2).tolist(),
        "pose2_adjoint": P2.AdjointMap().tolist(),
        "pose2_exp_derivative": gtsam.Pose2.ExpmapDerivative(x2).tolist(),
        "pose2_log_derivative": gtsam.Pose2.LogmapDerivative(P2).tolist(),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=60)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    doc = {
        "about": __doc__.strip(),
        "gtsam_version": importlib.metadata.version("gtsam"),
        "seed": args.seed,
        "cases": [case(rng, k) for k in range(args.n)],
    }
    json.dump(doc, sys.stdout)


if __name__ == "__main__":
    main()
