"""The gsgtrack pair-prior worker protocol (gsgtrack-prior/1) on the
worker's side, shared by scripts/replay_worker.py and
scripts/dust3r_worker.py; specified in crates/track/src/prior/worker.rs.

    inp, out = Exact(sys.stdin.buffer), sys.stdout.buffer
    write_message(out, {"protocol": PROTOCOL, "name": "my prior"})
    while (req := read_request(inp)) is not None:
        head, (rgb_u, mask_u, rgb_v, mask_v) = req
        u, v = head["pair"]
        write_message(out, {"pair": [u, v], "ok": True}, [pts_u, pts_v, conf_u, conf_v])
"""
import io
import json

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


def read_request(inp):
    """The next request from an Exact stream: (header dict, [rgb_u, mask_u,
    rgb_v, mask_v]), or None at the end of input."""
    line = inp.raw.readline()
    if not line:
        return None
    head = json.loads(line)
    arrays = [np.lib.format.read_array(inp) for _ in range(4)]
    return head, arrays


def write_message(out, head, arrays=()):
    """One message: the JSON line, then each array as .npy."""
    out.write((json.dumps(head) + "\n").encode())
    for a in arrays:
        b = io.BytesIO()
        np.save(b, np.ascontiguousarray(a))
        out.write(b.getvalue())
    out.flush()
