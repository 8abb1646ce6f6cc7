#!/usr/bin/env python3
"""The official DUSt3R as an online gsgtrack pair prior (protocol
gsgtrack-prior/1, see crates/track/src/prior/worker.rs):

    gsgtrack run --seq SEQ --out OUT --mask SEQ/first_mask.png \\
        --prior "worker:python scripts/dust3r_worker.py --weights W"

The tracker sends each pair of crops as it needs it (its own crops, so
propagated masks work); this worker answers with DUSt3R's pointmaps and
confidences at the crops' size.

Input size. DUSt3R's 512 models were trained at 512 pixels on the long
side, landscape, aspect 4:3 to 3.2:1; the 224 model at 224 x 224. The
tracker's crop (any size, 128 x 128 by default) is therefore scaled to fit
the model's canvas (512 x 384, or 224 x 224 with --size 224) and centred
on it, the rest black; the pointmaps and confidences are sampled back at
the crop's pixel centres (bilinear). The crop pixels keep square pixels,
so DUSt3R's implied focal length stays that of the crop.

Checkpoints. A Hugging Face name loads through
AsymmetricCroCo3DStereo.from_pretrained; a local .pth file is read with
torch.load(weights_only=False), because DUSt3R's checkpoints hold an
argparse.Namespace that torch >= 2.6 refuses to unpickle by default (only
load files you trust), then built as dust3r.model.load_model builds it.

Requirements (not installed by this repository; the weights are the
user's): a checkout of https://github.com/naver/dust3r on PYTHONPATH, its
requirements (torch). `--self-test` checks the canvas geometry with numpy
alone (the test suite runs it).
"""
import argparse
import sys

import numpy as np

from worker_protocol import PROTOCOL, Exact, read_request, write_message


def canvas_placement(h, w, canvas_h, canvas_w):
    """Scale s and offset (ox, oy) putting an h x w crop, aspect kept, in
    the middle of the canvas: crop pixel centre (i + 0.5, j + 0.5) lands at
    canvas (ox + s (i + 0.5), oy + s (j + 0.5))."""
    s = min(canvas_w / w, canvas_h / h)
    return s, 0.5 * (canvas_w - s * w), 0.5 * (canvas_h - s * h)


def sample_bilinear(img, xs, ys):
    """img (H x W x C) at continuous pixel coordinates (pixel centres at
    +0.5), edge-clamped."""
    h, w = img.shape[:2]
    fx, fy = np.clip(xs - 0.5, 0, w - 1), np.clip(ys - 0.5, 0, h - 1)
    x0, y0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    top = img[y0, x0] * (1 - ax) + img[y0, x1] * ax
    bottom = img[y1, x0] * (1 - ax) + img[y1, x1] * ax
    return top * (1 - ay) + bottom * ay


def to_canvas(rgb, canvas_h, canvas_w):
    """The crop (h x w x 3, uint8) scaled onto a black canvas, float in
    [0, 1]."""
    h, w = rgb.shape[:2]
    s, ox, oy = canvas_placement(h, w, canvas_h, canvas_w)
    jj, ii = np.meshgrid(np.arange(canvas_h) + 0.5, np.arange(canvas_w) + 0.5, indexing="ij")
    # Canvas pixel centre -> crop continuous coordinates.
    cx, cy = (ii - ox) / s, (jj - oy) / s
    inside = ((cx >= 0) & (cx <= w) & (cy >= 0) & (cy <= h))[..., None]
    return sample_bilinear(rgb.astype(np.float32) / 255.0, cx, cy) * inside


def from_canvas(field, h, w):
    """A canvas-sized field (canvas_h x canvas_w x C) back at the h x w
    crop's pixel centres."""
    canvas_h, canvas_w = field.shape[:2]
    s, ox, oy = canvas_placement(h, w, canvas_h, canvas_w)
    jj, ii = np.meshgrid(np.arange(h) + 0.5, np.arange(w) + 0.5, indexing="ij")
    return sample_bilinear(field, ox + s * ii, oy + s * jj)


def self_test():
    # A linear field survives the round trip exactly (bilinear sampling of
    # a linear function), and the crop's content lands where it should.
    for h, w, ch, cw in [(128, 128, 384, 512), (96, 160, 384, 512), (128, 128, 224, 224)]:
        s, ox, oy = canvas_placement(h, w, ch, cw)
        jj, ii = np.meshgrid(np.arange(ch) + 0.5, np.arange(cw) + 0.5, indexing="ij")
        field = np.stack([(ii - ox) / s, (jj - oy) / s, np.ones_like(ii)], -1)
        back = from_canvas(field, h, w)
        jc, ic = np.meshgrid(np.arange(h) + 0.5, np.arange(w) + 0.5, indexing="ij")
        err = max(np.abs(back[..., 0] - ic).max(), np.abs(back[..., 1] - jc).max())
        assert err < 1e-9, (h, w, ch, cw, err)
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[h // 2 - 4 : h // 2 + 4, w // 2 - 4 : w // 2 + 4] = 255
        c = to_canvas(rgb, ch, cw)
        assert c[ch // 2, cw // 2].min() > 0.99 and c[0, 0].max() == 0.0, (h, w)
    print("dust3r_worker self-test: ok")


def load_model(weights, device):
    import os

    import torch

    try:
        from dust3r.model import AsymmetricCroCo3DStereo  # noqa: F401
    except ImportError as e:
        sys.exit(f"cannot import DUSt3R ({e}): put a checkout of naver/dust3r on PYTHONPATH")
    if os.path.isfile(weights):
        import dust3r.model as dm

        ckpt = torch.load(weights, map_location="cpu", weights_only=False)
        spec = ckpt["args"].model.replace("ManyAR_PatchEmbed", "PatchEmbedDust3R")
        if "landscape_only" not in spec:
            spec = spec[:-1] + ", landscape_only=False)"
        else:
            spec = spec.replace(" ", "").replace("landscape_only=True", "landscape_only=False")
        net = eval(spec, vars(dm))
        net.load_state_dict(ckpt["model"], strict=False)
        return net.to(device).eval()
    return dm_from_pretrained(weights, device)


def dm_from_pretrained(name, device):
    from dust3r.model import AsymmetricCroCo3DStereo

    return AsymmetricCroCo3DStereo.from_pretrained(name).to(device).eval()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", help="DUSt3R checkpoint file or Hugging Face name")
    ap.add_argument("--size", type=int, choices=[512, 224], default=512,
                    help="the model's input: 512 (512 x 384 canvas) or 224 (224 x 224)")
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--self-test", action="store_true")
    args = ap.parse_args()
    if args.self_test:
        return self_test()
    if not args.weights:
        sys.exit("--weights is required")
    import torch
    from dust3r.inference import inference

    canvas_h, canvas_w = (384, 512) if args.size == 512 else (224, 224)
    model = load_model(args.weights, args.device)
    inp, out = Exact(sys.stdin.buffer), sys.stdout.buffer
    write_message(out, {"protocol": PROTOCOL, "name": f"DUSt3R {args.weights} at {canvas_w}x{canvas_h}"})
    while True:
        req = read_request(inp)
        if req is None:
            return 0
        head, (rgb_u, _mask_u, rgb_v, _mask_v) = req
        u, v = head["pair"]
        try:
            views = []
            for k, rgb in enumerate([rgb_u, rgb_v]):
                img = to_canvas(rgb, canvas_h, canvas_w) * 2.0 - 1.0  # DUSt3R's ImgNorm
                tensor = torch.from_numpy(img.astype(np.float32)).permute(2, 0, 1)[None]
                views.append({"img": tensor, "true_shape": np.int32([[canvas_h, canvas_w]]),
                              "idx": k, "instance": str(k)})
            res = inference([(views[0], views[1])], model, args.device, batch_size=1, verbose=False)
            p1, p2 = res["pred1"], res["pred2"]
            (hu, wu), (hv, wv) = rgb_u.shape[:2], rgb_v.shape[:2]
            pts_u = from_canvas(p1["pts3d"][0].cpu().numpy(), hu, wu)
            pts_v = from_canvas(p2["pts3d_in_other_view"][0].cpu().numpy(), hv, wv)
            conf_u = from_canvas(p1["conf"][0].cpu().numpy()[..., None], hu, wu)[..., 0]
            conf_v = from_canvas(p2["conf"][0].cpu().numpy()[..., None], hv, wv)[..., 0]
        except Exception as e:  # the tracker reports it, naming the pair
            write_message(out, {"pair": [u, v], "ok": False, "error": f"{type(e).__name__}: {e}"})
            continue
        arrays = [a.astype(np.float32) for a in (pts_u, pts_v, conf_u, conf_v)]
        write_message(out, {"pair": [u, v], "ok": True}, arrays)


if __name__ == "__main__":
    sys.exit(main())
