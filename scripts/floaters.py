#!/usr/bin/env python3
"""Where a run's floaters come from: for each given frame, the opaque
Gaussians of OUT/model.ply classified by where their centre falls in that
frame's full-resolution masks (object, hand, background) at the run's
reported pose, and each rendered pixel that lies on neither mask (a
floater pixel, every 7th sampled) given to the nearest opaque Gaussian
whose 3-sigma disc covers it (docs/RESULTS.md "Floaters beyond the crop").

    python scripts/floaters.py SEQ OUT [FRAME ...]

SEQ is a `gsgtrack synth` sequence (masks/, masks_occluder/, cam_K.txt),
OUT the `gsgtrack run` output on it (model.ply, poses/, renders/). Needs
numpy and Pillow.
"""
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from PIL import Image


def load_ply(path):
    raw = path.read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    header = raw[:end].decode().splitlines()
    n = int(next(l for l in header if l.startswith("element vertex")).split()[-1])
    props = [l.split()[-1] for l in header if l.startswith("property")]
    a = np.frombuffer(raw[end:end + n * len(props) * 4], dtype="<f4").reshape(n, len(props))
    col = {p: i for i, p in enumerate(props)}
    xyz = a[:, [col["x"], col["y"], col["z"]]]
    opacity = 1 / (1 + np.exp(-a[:, col["opacity"]]))
    scale = np.exp(a[:, [col["scale_0"], col["scale_1"], col["scale_2"]]]).max(1)
    return xyz, opacity, scale


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    seq, out = Path(sys.argv[1]), Path(sys.argv[2])
    frames = [int(f) for f in sys.argv[3:]] or [60, 80, 95]
    xyz, opacity, scale = load_ply(out / "model.ply")
    k = np.loadtxt(seq / "cam_K.txt")
    opaque = np.nonzero(opacity > 0.3)[0]
    for f in frames:
        t = np.loadtxt(out / "poses" / f"{f:06d}.txt")
        pc = xyz @ t[:3, :3].T + t[:3, 3]
        u = k[0, 0] * pc[:, 0] / pc[:, 2] + k[0, 2]
        v = k[1, 1] * pc[:, 1] / pc[:, 2] + k[1, 2]
        radius = 3 * k[0, 0] * scale / pc[:, 2]
        mask = np.array(Image.open(seq / "masks" / f"{f:06d}.png")) > 0
        hand = np.array(Image.open(seq / "masks_occluder" / f"{f:06d}.png")) > 0
        h, w = mask.shape
        ui, vi = np.clip(u.astype(int), 0, w - 1), np.clip(v.astype(int), 0, h - 1)
        cls = np.where(mask[vi, ui], "object", np.where(hand[vi, ui], "hand", "background"))
        render = np.array(Image.open(out / "renders" / f"{f:06d}.png").convert("RGB"))
        floater = (render.astype(float).sum(2) > 30) & ~mask & ~hand
        covered = Counter()
        ys, xs = np.nonzero(floater)
        for y, x in list(zip(ys, xs))[::7]:
            d = np.hypot(u[opaque] - x - 0.5, v[opaque] - y - 0.5)
            inside = d < radius[opaque]
            if inside.any():
                covered[str(cls[opaque[np.argmin(np.where(inside, d, np.inf))]])] += 1
            else:
                covered["none"] += 1
        centres = Counter(str(c) for c in cls[opaque])
        print(f"frame {f}: opaque Gaussians by centre {dict(centres)}; "
              f"{int(floater.sum())} floater pixels, sampled ones covered by {dict(covered)}")


if __name__ == "__main__":
    main()
