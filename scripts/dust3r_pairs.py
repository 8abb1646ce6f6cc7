#!/usr/bin/env python3
"""Pair priors from the official DUSt3R, for `gsgtrack run --prior file:DIR`.

The tracker asks its pair prior for pointmaps of image pairs (u, v): (0, 0)
when it initialises, (keyframe, current frame) when a frame becomes a
keyframe or must be relocalised. Which keyframes there will be is only
known while tracking, so this script computes every pair the tracker may
ask for: (0, 0) and all (u, v) with u < v and v - u <= --max-gap (default:
no limit, N (N - 1) / 2 pairs; --max-gap 30 is plenty for keyframes every
few frames, and a missing pair is a clear error naming it).

Each pair is written as DIR/{u:06}_{v:06}.npz with
    pts_u, pts_v   H x W x 3 float32: DUSt3R's pred1 pts3d and pred2
                   pts3d_in_other_view, both in camera u's frame
    conf_u, conf_v H x W float32: DUSt3R's confidences (>= 1)
    crop_u, crop_v [x0, y0, scale] float64: the crop of each frame
at the tracker's working size H x W (crop.size = [W, H] of the tracker's
configuration). The crops follow crates/track/src/crop.rs exactly: the
mask's bounding box in continuous pixel coordinates grown by `margin`
times its larger side, widened to the working aspect ratio about its
centre; crop pixel (i, j) samples the image at x0 + (i + 0.5) / scale
(bilinear, 0 outside). The tracker checks crop_u / crop_v against its own.

DUSt3R needs the working size to be a multiple of 16 on both sides: use
crop.size = [512, 384] with DUSt3R_ViTLarge_BaseDecoder_512_dpt (the
paper's setting) or [224, 224] with the 224 model.

Requirements (not installed by this repository; the weights are the
user's): a checkout of https://github.com/naver/dust3r on PYTHONPATH, its
requirements (torch), and a checkpoint file or Hugging Face model name.

    python scripts/dust3r_pairs.py --seq SEQ --config configs/gsgtrack.toml \
        --weights naver/DUSt3R_ViTLarge_BaseDecoder_512_dpt --out SEQ/dust3r
    gsgtrack run --config configs/gsgtrack.toml --seq SEQ --out OUT --prior file:SEQ/dust3r
"""

import argparse
import os
import re
import sys
import tomllib

import numpy as np



IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")


def natural_key(name):
    """The frame order of gsgtrack's Sequence::open (natural_cmp in
    crates/eval/src/io/sequence.rs): runs of digits compare as numbers
    (leading zeros ignored) and before runs of other characters, which
    compare as text; ties by the whole name."""
    runs = re.findall(r"\d+|\D+", name)
    key = [(0, len(r.lstrip("0")), r.lstrip("0")) if r.isdigit() else (1, r) for r in runs]
    return (key, name)


def frame_files(rgb_dir):
    """(stem, path) of the frames in rgb_dir in the tracker's order: decimal
    seconds (1305031102.175304) by value, anything else naturally."""
    files = sorted(
        (os.path.splitext(n)[0], os.path.join(rgb_dir, n))
        for n in os.listdir(rgb_dir)
        if os.path.splitext(n)[1].lower() in IMAGE_EXTENSIONS and os.path.isfile(os.path.join(rgb_dir, n))
    )
    stems = [s for s, _ in files]
    if len(set(stems)) != len(stems):
        dup = sorted(s for s in set(stems) if stems.count(s) > 1)[0]
        sys.exit(f"{rgb_dir}: two frames are named '{dup}'; keep one")
    decimal = all(re.fullmatch(r"\d*\.\d*", s) and s != "." for s in stems)
    if decimal:
        return sorted(files, key=lambda f: float(f[0]))
    return sorted(files, key=lambda f: natural_key(f[0]))


def read_mask(path):
    """A mask as the tracker reads it: the first channel after expanding
    grey and palettes to RGB, non-zero = object."""
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))[..., 0] > 0

def crop_around_mask(mask, size, margin):
    """(x0, y0, scale) of the tracker's crop of a boolean mask (H x W)."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    x_lo, x_hi = float(xs.min()), float(xs.max() + 1)
    y_lo, y_hi = float(ys.min()), float(ys.max() + 1)
    bw, bh = x_hi - x_lo, y_hi - y_lo
    grow = margin * max(bw, bh)
    cw, ch = bw + 2 * grow, bh + 2 * grow
    aspect = size[0] / size[1]
    if cw / ch < aspect:
        cw = ch * aspect
    else:
        ch = cw / aspect
    cx, cy = 0.5 * (x_lo + x_hi), 0.5 * (y_lo + y_hi)
    return (cx - 0.5 * cw, cy - 0.5 * ch, size[0] / cw)


def resample_bilinear(img, crop, size):
    """The crop of an H x W x C float image, bilinear, 0 outside."""
    x0, y0, s = crop
    w, h = size
    h_img, w_img = img.shape[:2]
    jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    fx = x0 + (ii + 0.5) / s - 0.5
    fy = y0 + (jj + 0.5) / s - 0.5
    x, y = np.floor(fx).astype(int), np.floor(fy).astype(int)
    ax, ay = (fx - x)[..., None], (fy - y)[..., None]

    def at(xx, yy):
        ok = (xx >= 0) & (yy >= 0) & (xx < w_img) & (yy < h_img)
        v = img[np.clip(yy, 0, h_img - 1), np.clip(xx, 0, w_img - 1)]
        return v * ok[..., None]

    top = at(x, y) * (1 - ax) + at(x + 1, y) * ax
    bottom = at(x, y + 1) * (1 - ax) + at(x + 1, y + 1) * ax
    return top * (1 - ay) + bottom * ay


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seq", required=True, help="sequence folder (rgb/, masks/)")
    ap.add_argument("--config", required=True, help="the tracker's TOML (crop.size, crop.margin)")
    ap.add_argument("--weights", required=True, help="DUSt3R checkpoint file or Hugging Face name")
    ap.add_argument("--out", required=True, help="output folder of the .npz pairs")
    ap.add_argument("--max-gap", type=int, default=0, help="largest v - u (0: all pairs)")
    ap.add_argument("--device", default="cuda")
    args = ap.parse_args()

    with open(args.config, "rb") as f:
        crop_cfg = tomllib.load(f).get("crop", {})
    size = crop_cfg.get("size", [128, 128])
    margin = crop_cfg.get("margin", 0.15)
    if size[0] % 16 or size[1] % 16:
        sys.exit(f"crop.size {size} must be a multiple of 16 on both sides for DUSt3R")

    from PIL import Image

    try:
        import torch
        from dust3r.inference import inference
        from dust3r.model import AsymmetricCroCo3DStereo
    except ImportError as e:
        sys.exit(f"cannot import DUSt3R ({e}): put a checkout of naver/dust3r on PYTHONPATH")

    frames = frame_files(os.path.join(args.seq, "rgb"))
    if not frames:
        sys.exit(f"{args.seq}/rgb holds no .png, .jpg or .jpeg frames")
    names = [n for n, _ in frames]
    views = []
    for i, (n, path) in enumerate(frames):
        rgb = np.asarray(Image.open(path).convert("RGB"), np.float32) / 255.0
        mpath = os.path.join(args.seq, "masks", n + ".png")
        if not os.path.isfile(mpath):
            sys.exit(f"{mpath} is missing")
        mask = read_mask(mpath)
        crop = crop_around_mask(mask, size, margin)
        if crop is None:
            views.append(None)  # not visible: the tracker never asks for it
            continue
        img = resample_bilinear(rgb, crop, size)  # H x W x 3 in [0, 1]
        tensor = torch.from_numpy(img * 2.0 - 1.0).permute(2, 0, 1)[None].float()
        views.append({"img": tensor, "true_shape": np.int32([[size[1], size[0]]]), "idx": i, "instance": str(i), "crop": crop})

    model = AsymmetricCroCo3DStereo.from_pretrained(args.weights).to(args.device).eval()
    pairs = [(0, 0)] + [(u, v) for v in range(len(names)) for u in range(v) if args.max_gap <= 0 or v - u <= args.max_gap]
    os.makedirs(args.out, exist_ok=True)
    strip = lambda d: {k: v for k, v in d.items() if k != "crop"}  # noqa: E731
    for k, (u, v) in enumerate(pairs):
        if views[u] is None or views[v] is None:
            continue
        out = inference([(strip(views[u]), strip(views[v]))], model, args.device, batch_size=1, verbose=False)
        p1, p2 = out["pred1"], out["pred2"]
        np.savez(
            os.path.join(args.out, f"{u:06}_{v:06}.npz"),
            pts_u=p1["pts3d"][0].cpu().numpy().astype(np.float32),
            pts_v=p2["pts3d_in_other_view"][0].cpu().numpy().astype(np.float32),
            conf_u=p1["conf"][0].cpu().numpy().astype(np.float32),
            conf_v=p2["conf"][0].cpu().numpy().astype(np.float32),
            crop_u=np.array(views[u]["crop"], np.float64),
            crop_v=np.array(views[v]["crop"], np.float64),
        )
        print(f"\rpair {k + 1}/{len(pairs)} ({u}, {v})", end="", file=sys.stderr)
    print(f"\nwrote {len(pairs)} pairs to {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
