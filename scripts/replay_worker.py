#!/usr/bin/env python3
"""A minimal gsgtrack pair-prior worker (protocol gsgtrack-prior/1) that
answers from recorded replies: DIR/UUUUUU_VVVVVV.reply, each a reply
message in its wire form (the JSON line and the four .npy arrays, as
`gsgtrack_track::prior::encode_reply` writes it).

It is the protocol's reference in a few lines (with worker_protocol.py,
and crates/track/src/prior/worker.rs for the specification) and the worker of
the protocol test, which records the simulated prior's replies and checks
that a run through this worker gives the same poses bit for bit. A real
worker (scripts/dust3r_worker.py) differs only in `predict`.

Usage: replay_worker.py DIR [--crash-at U,V] [--hang-at U,V]
                            [--garbage-at U,V] [--refuse-at U,V]
The --*-at options make it misbehave on one pair, for the error tests:
exit with status 3, sleep, send a wrong-shaped array, or answer ok=false.
"""
import argparse
import os
import sys
import time

import numpy as np

from worker_protocol import PROTOCOL, Exact, read_request, write_message


def pair_arg(s):
    return tuple(int(x) for x in s.split(",")) if s else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    for flag in ["--crash-at", "--hang-at", "--garbage-at", "--refuse-at"]:
        ap.add_argument(flag, type=pair_arg)
    args = ap.parse_args()
    inp, out = Exact(sys.stdin.buffer), sys.stdout.buffer
    write_message(out, {"protocol": PROTOCOL, "name": f"replay of {args.dir}"})
    while True:
        req = read_request(inp)
        if req is None:
            return 0
        head, (rgb_u, mask_u, rgb_v, mask_v) = req
        u, v = head["pair"]
        view_u = head["views"][0]
        assert rgb_u.shape == (view_u["height"], view_u["width"], 3) and rgb_u.dtype == np.uint8
        assert mask_u.shape == rgb_u.shape[:2] and mask_u.dtype == np.bool_
        assert rgb_v.shape[2] == 3 and mask_v.dtype == np.bool_
        if (u, v) == args.crash_at:
            print(f"replay_worker: crashing on pair ({u}, {v}) as asked", file=sys.stderr)
            sys.stderr.flush()
            os._exit(3)
        if (u, v) == args.hang_at:
            time.sleep(3600)
        if (u, v) == args.garbage_at:
            h, w = rgb_u.shape[:2]
            z = np.zeros((h, w + 1, 3), np.float32)
            write_message(out, {"pair": [u, v], "ok": True}, [z, z, z[..., 0], z[..., 0]])
            continue
        path = os.path.join(args.dir, f"{u:06d}_{v:06d}.reply")
        if (u, v) == args.refuse_at or not os.path.exists(path):
            write_message(out, {"pair": [u, v], "ok": False, "error": f"no recorded reply {path}"})
            continue
        with open(path, "rb") as f:
            out.write(f.read())
        out.flush()


if __name__ == "__main__":
    sys.exit(main())
