"""The GTSAM oracle of gsgtrack_graph::testing::gtsam. The Rust harness runs
this file as `python -c <this file>` (it is compiled into the crate), sends
the cases as JSON on stdin and reads the answers as JSON from stdout.

Input: {"cases": [{"values": [[key, type, numbers], ...],
                   "factors": ["python expression", ...],
                   "graph": bool, "ordering": [key, ...]}]}
types: "Pose2" (x, y, theta), "Pose3" (4x4 row-major), "Similarity3"
(GTSAM's 4x4 [[R, t], [0, 1/s]] row-major), "Rot3" (3x3 row-major),
"Vector" (Point3 when it has 3 entries).

Each factor expression is evaluated with `gtsam`, `np` and the helpers
below in scope. For every factor the answer holds its error and its
linearisation (A whitened and robustly reweighted, in GTSAM's tangent
order, the keys in the factor's order, and b). With "graph": the graph's
error, the Hessian (H, eta) in "ordering", the values after one
Gauss-Newton iteration, and Gauss-Newton and Levenberg-Marquardt to
convergence (default parameters: final error, iterations).
"""
import json
import sys

import numpy as np
import gtsam


def point_to_transformed(transform, source, target, noise, group="Pose3"):
    """r = target - T * source, T a Pose3 or a Similarity3 (s (R p + t)) at
    key `transform`, target a Point3 key (int) or a fixed 3-vector. The
    action and its Jacobians are GTSAM's `transformFrom`."""
    source = np.asarray(source, dtype=float)
    variable = isinstance(target, int)
    keys = [transform, target] if variable else [transform]
    fixed = None if variable else np.asarray(target, dtype=float)
    cols = 6 if group == "Pose3" else 7

    def error(this, values, H):
        k = this.keys()
        t = values.atPose3(k[0]) if group == "Pose3" else values.atSimilarity3(k[0])
        q = values.atPoint3(k[1]) if variable else fixed
        h1 = np.zeros((3, cols), order="F")
        h2 = np.zeros((3, 3), order="F")
        p = t.transformFrom(source, h1, h2)
        if H is not None:
            H[0] = -h1
            if variable:
                H[1] = np.eye(3)
        return q - p

    return gtsam.CustomFactor(noise, gtsam.KeyVector(keys), error)


def read_value(kind, x):
    x = np.asarray(x, dtype=float)
    if kind == "Pose2":
        return gtsam.Pose2(x[0], x[1], x[2])
    if kind == "Pose3":
        return gtsam.Pose3(x.reshape(4, 4))
    if kind == "Similarity3":
        m = x.reshape(4, 4)
        return gtsam.Similarity3(gtsam.Rot3(m[:3, :3]), m[:3, 3], 1.0 / m[3, 3])
    if kind == "Rot3":
        return gtsam.Rot3(x.reshape(3, 3))
    if kind == "Vector":
        return x
    raise ValueError(f"unknown value type {kind}")


def write_value(values, key, kind):
    if kind == "Pose2":
        p = values.atPose2(key)
        return [p.x(), p.y(), p.theta()]
    if kind == "Pose3":
        return values.atPose3(key).matrix().flatten().tolist()
    if kind == "Similarity3":
        return values.atSimilarity3(key).matrix().flatten().tolist()
    if kind == "Rot3":
        return values.atRot3(key).matrix().flatten().tolist()
    if kind == "Vector":
        return np.asarray(values.atVector(key)).tolist()
    raise ValueError(kind)


def solve(case):
    values = gtsam.Values()
    kinds = {}
    for key, kind, x in case["values"]:
        values.insert(key, read_value(kind, x))
        kinds[key] = kind
    scope = {"gtsam": gtsam, "np": np, "point_to_transformed": point_to_transformed}
    graph = gtsam.NonlinearFactorGraph()
    factors = []
    for i, expr in enumerate(case["factors"]):
        try:
            f = eval(expr, scope)
        except Exception as e:  # report which expression failed
            raise RuntimeError(f"factor {i}: {expr!r}: {e}") from e
        graph.add(f)
        jf = f.linearize(values)
        a, b = jf.jacobian()
        factors.append({
            "keys": [int(k) for k in f.keys()],
            "error": f.error(values),
            "a": np.asarray(a).tolist(),
            "b": np.asarray(b).tolist(),
        })
    out = {"factors": factors}
    if case.get("graph"):
        out["error"] = graph.error(values)
        ordering = gtsam.Ordering()
        for k in case["ordering"]:
            ordering.push_back(k)
        h, eta = graph.linearize(values).hessian(ordering)
        out["hessian"] = np.asarray(h).tolist()
        out["eta"] = np.asarray(eta).tolist()
        gn = gtsam.GaussNewtonOptimizer(graph, values, gtsam.GaussNewtonParams())
        gn.iterate()
        step = gn.values()
        out["gn_step"] = [[k, write_value(step, k, kinds[k])] for k, _, _ in case["values"]]
        gn = gtsam.GaussNewtonOptimizer(graph, values, gtsam.GaussNewtonParams())
        res = gn.optimize()
        out["gn_error"] = graph.error(res)
        out["gn_iterations"] = int(gn.iterations())
        lm = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams())
        res = lm.optimize()
        out["lm_error"] = graph.error(res)
        out["lm_iterations"] = int(lm.iterations())
    return out


def main():
    doc = json.load(sys.stdin)
    answers = []
    for i, case in enumerate(doc["cases"]):
        try:
            answers.append(solve(case))
        except Exception as e:
            print(f"case {i}: {e}", file=sys.stderr)
            sys.exit(1)
    json.dump({"gtsam_version": getattr(gtsam, "__version__", "unknown"), "cases": answers},
              sys.stdout)
    print()


main()
