#!/usr/bin/env python3
"""Per-frame object masks from SAM 2's video predictor, for sequences
where `gsgtrack run --mask` (propagation from the tracker's own model) is
not enough: long occlusions, fast motion, objects whose colours the
background shares.

    pip install sam2            # SAM 2 (Meta), with torch; a GPU helps
    python scripts/sam2_masks.py --seq SEQ --first-mask FIRST.png
    gsgtrack run --seq SEQ --out OUT --prior worker:...

Reads SEQ/rgb/ (PNG or JPEG, in the tracker's natural order of names) and
the first frame's mask (non-zero = object), and writes SEQ/masks/NAME.png
(0 / 255) for every frame: the first frame's mask as given, the others
SAM 2's propagation of it (mask logits > 0). A frame where SAM 2 loses the
object gets an empty mask, which the tracker reads as "not visible" and
relocalises after.

SAM 2 reads a folder of JPEG frames named by their index; the frames are
written there first (--work, a temporary folder by default). The model is
--model (a Hugging Face name, facebook/sam2.1-hiera-large by default); it
is downloaded by SAM 2 itself on first use, never by gsgtrack.

Not run in this repository's tests (no weights, no GPU here).
"""
import argparse
import os
import re
import shutil
import sys
import tempfile

import numpy as np

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")


def natural_key(name):
    """gsgtrack's frame order (natural_cmp in crates/eval/src/io/sequence.rs)."""
    runs = re.findall(r"\d+|\D+", name)
    key = [(0, len(r.lstrip("0")), r.lstrip("0")) if r.isdigit() else (1, r) for r in runs]
    return (key, name)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seq", required=True, help="sequence folder (rgb/)")
    ap.add_argument("--first-mask", required=True, help="the first frame's mask (PNG, non-zero = object)")
    ap.add_argument("--model", default="facebook/sam2.1-hiera-large")
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--work", help="folder for SAM 2's JPEG frames (default: a temporary one)")
    args = ap.parse_args()

    from PIL import Image

    try:
        import torch
        from sam2.sam2_video_predictor import SAM2VideoPredictor
    except ImportError as e:
        sys.exit(f"cannot import SAM 2 ({e}): pip install sam2")

    rgb_dir = os.path.join(args.seq, "rgb")
    names = sorted(
        (n for n in os.listdir(rgb_dir) if os.path.splitext(n)[1].lower() in IMAGE_EXTENSIONS),
        key=lambda n: natural_key(os.path.splitext(n)[0]),
    )
    if not names:
        sys.exit(f"{rgb_dir} holds no .png, .jpg or .jpeg frames")
    first = np.asarray(Image.open(args.first_mask).convert("RGB"))[..., 0] > 0
    if not first.any():
        sys.exit(f"{args.first_mask}: the mask is empty")
    work = args.work or tempfile.mkdtemp(prefix="sam2-frames-")
    os.makedirs(work, exist_ok=True)
    for i, n in enumerate(names):
        Image.open(os.path.join(rgb_dir, n)).convert("RGB").save(os.path.join(work, f"{i:06d}.jpg"), quality=95)
    out_dir = os.path.join(args.seq, "masks")
    os.makedirs(out_dir, exist_ok=True)
    predictor = SAM2VideoPredictor.from_pretrained(args.model, device=args.device)
    with torch.inference_mode():
        state = predictor.init_state(video_path=work)
        predictor.add_new_mask(state, frame_idx=0, obj_id=1, mask=first)
        done = set()
        for idx, _obj_ids, logits in predictor.propagate_in_video(state):
            mask = first if idx == 0 else (logits[0, 0] > 0).cpu().numpy()
            stem = os.path.splitext(names[idx])[0]
            Image.fromarray(mask.astype(np.uint8) * 255).save(os.path.join(out_dir, stem + ".png"))
            done.add(idx)
            print(f"\rmask {len(done)}/{len(names)}", end="", file=sys.stderr)
    print(f"\nwrote {len(done)} masks to {out_dir}", file=sys.stderr)
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
