#!/usr/bin/env python3
"""A minimal gsgtrack pair-prior worker (protocol gsgtrack-prior/1) that
answers from recorded replies: DIR/UUUUUU_VVVVVV.reply, each a reply
message in its wire form (the JSON line and the four .npy arrays, as
`gsgtrack_track::prior::encode_reply` writes it).

It is the protocol's reference in a few lines (see `io_*` below, and
crates/track/src/prior/worker.rs for the specification) and the worker of
the protocol test, which records the simulated prior's replies and checks
that a run through this worker gives the same poses bit for bit. A real
worker (scripts/dust3r_worker.py) differs only in `predict`.

Usage: replay_worker.py DIR [--crash-at U,V] [--hang-at U,V]
                            [--garbage-at U,V] [--refuse-at U,V]
The --*-at options make it misbehave on one pair, for the error tests:
exit with status 3, sleep, send a wrong-shaped array, or answer ok=false.
"""
import argparse
import io
import json
import os
import sys
import time

import numpy as np

PROTOCOL = "gsgtrack-prior/1"


class Exact:
    """A stream whose read(n) returns exactly n bytes (or fewer at EOF):
    numpy's .npy reader then never seeks and never reads ahead."""

    def __init__(self, raw):
        self.raw = raw

    def read(self, n):
        out = b""
        while len(out) < n:
            chunk = self.raw.read(n - len(out))
            if not chunk:
                break
            out += chunk
        return out


def io_read_request(inp):
    """The next request: (header dict, [rgb_u, mask_u, rgb_v, mask_v]) or
    None at the end of input."""
    line = inp.raw.readline()
    if not line:
        return None
    head = json.loads(line)
    arrays = [np.lib.format.read_array(inp) for _ in range(4)]
    return head, arrays


def io_write(out, head, arrays=()):
    """One message: the JSON line, then each array as .npy."""
    out.write((json.dumps(head) + "\n").encode())
    for a in arrays:
        b = io.BytesIO()
        np.save(b, np.ascontiguousarray(a))
        out.write(b.getvalue())
    out.flush()


def pair_arg(s):
    return tuple(int(x) for x in s.split(",")) if s else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    for flag in ["--crash-at", "--hang-at", "--garbage-at", "--refuse-at"]:
        ap.add_argument(flag, type=pair_arg)
    args = ap.parse_args()
    inp, out = Exact(sys.stdin.buffer), sys.stdout.buffer
    io_write(out, {"protocol": PROTOCOL, "name": f"replay of {args.dir}"})
    while True:
        req = io_read_request(inp)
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
            io_write(out, {"pair": [u, v], "ok": True}, [z, z, z[..., 0], z[..., 0]])
            continue
        path = os.path.join(args.dir, f"{u:06d}_{v:06d}.reply")
        if (u, v) == args.refuse_at or not os.path.exists(path):
            io_write(out, {"pair": [u, v], "ok": False, "error": f"no recorded reply {path}"})
            continue
        with open(path, "rb") as f:
            out.write(f.read())
        out.flush()


if __name__ == "__main__":
    sys.exit(main())
