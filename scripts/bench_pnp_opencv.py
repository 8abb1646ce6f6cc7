"""OpenCV peer of `gsgtrack bench pnp`: times cv2.solvePnPRansac (SQPnP,
8 px, confidence 0.999, 2000 iterations) followed by cv2.solvePnPRefineLM on
its inliers, on a case in the project's PnP oracle format, and prints JSON.

Usage: python bench_pnp_opencv.py CASE.json REPEAT
Pixels in the case use pixel centres at +0.5; OpenCV gets u - 0.5, v - 0.5
and cx - 0.5, cy - 0.5 (the pose is unchanged).
"""
import json
import sys
import time

import cv2
import numpy as np


def main():
    case = json.load(open(sys.argv[1]))
    repeat = int(sys.argv[2])
    pts = np.asarray(case["points_obj"], dtype=np.float64)
    pix = np.asarray(case["pixels"], dtype=np.float64) - 0.5
    k = np.asarray(case["K"], dtype=np.float64).copy()
    k[0, 2] -= 0.5
    k[1, 2] -= 0.5
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            pts, pix, k, None, iterationsCount=2000, reprojectionError=8.0,
            confidence=0.999, flags=cv2.SOLVEPNP_SQPNP)
        if ok and inl is not None:
            idx = inl[:, 0]
            rvec, tvec = cv2.solvePnPRefineLM(pts[idx], pix[idx], k, None, rvec, tvec)
        times.append((time.perf_counter() - t0) * 1e3)
    out = {"version": cv2.__version__, "median_ms": float(np.median(times)),
           "inliers": int(0 if inl is None else len(inl))}
    if "cam_from_obj_true" in case and ok:
        t = np.asarray(case["cam_from_obj_true"])
        r, _ = cv2.Rodrigues(rvec)
        c = np.clip((np.trace(r.T @ t[:3, :3]) - 1) / 2, -1, 1)
        out["rotation_error_deg"] = float(np.degrees(np.arccos(c)))
        out["translation_error_m"] = float(np.linalg.norm(tvec[:, 0] - t[:3, 3]))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
