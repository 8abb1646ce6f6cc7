"""Shared fixtures: the CLI binary, a short synthetic sequence, a fast
configuration, and a reader of sequence folders that gives the arrays
exactly as the CLI's sequence reader sees them."""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
MUSTARD = REPO / "assets" / "ycb" / "006_mustard_bottle_textured.gltf"

# The CLI end-to-end tests' configuration (crates/cli/tests/track.rs): a
# 64 x 64 working crop, the CPU renderer (byte-identical reruns).
FAST_CONFIG = """
checkpoint_every = 3
renderer = "cpu"
[crop]
size = [64, 64]
[init]
gaussians = 1200
iterations = 150
[tracking]
iterations = 50
[mapping]
iterations = 40
insert_gaussians = 300
final_iterations = 60
"""

FRAMES = 8


def _required(what):
    """Skips, or fails under CI=true, when a tool the test needs is missing."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"{what} is missing (CI=true: not skipped)")
    pytest.skip(f"{what} is missing")


@pytest.fixture(scope="session")
def gsgtrack_bin():
    """The CLI: $GSGTRACK_BIN, else the workspace's release build."""
    p = Path(os.environ.get("GSGTRACK_BIN", REPO / "target" / "release" / "gsgtrack"))
    if not p.is_file():
        _required(f"the gsgtrack binary ({p}; cargo build --release -p gsgtrack-cli)")
    return p


def cli(bin_path, *args, check=True):
    r = subprocess.run([str(bin_path), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"gsgtrack {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r


@pytest.fixture(scope="session")
def seq(tmp_path_factory, gsgtrack_bin):
    """An 8-frame synthetic `ho3d` sequence at 320 x 240 (hand occluder
    masks included)."""
    out = tmp_path_factory.mktemp("seq") / "seq"
    cli(gsgtrack_bin, "synth", "--preset", "ho3d", "--frames", FRAMES, "--seed", 3,
        "--width", 320, "--height", 240, "--object", MUSTARD, "--out", out)
    return out


@pytest.fixture(scope="session")
def config(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "fast.toml"
    p.write_text(FAST_CONFIG)
    return p


@pytest.fixture(scope="session")
def cli_run(tmp_path_factory, gsgtrack_bin, seq, config):
    """`gsgtrack run` on the sequence: the reference the bindings must repeat."""
    out = tmp_path_factory.mktemp("cli") / "run"
    cli(gsgtrack_bin, "run", "--quiet", "--config", config, "--seq", seq, "--out", out)
    return out


def frame_names(seq_dir):
    return sorted(p.stem for p in (Path(seq_dir) / "rgb").glob("*.png"))


def read_mask(path):
    """Non-zero first channel = set (the sequence reader's rule)."""
    a = np.array(Image.open(path))
    return (a[..., 0] if a.ndim == 3 else a) != 0


def read_frames(seq_dir):
    """(K, frames): each frame a dict of step()'s keyword arguments, read
    as the CLI reads them (depth only for the first frame, in metres as
    float32 millimetres / 1000)."""
    seq_dir = Path(seq_dir)
    K = np.loadtxt(seq_dir / "cam_K.txt")
    frames = []
    for i, name in enumerate(frame_names(seq_dir)):
        f = {
            "rgb": np.array(Image.open(seq_dir / "rgb" / f"{name}.png").convert("RGB")),
            "mask": read_mask(seq_dir / "masks" / f"{name}.png"),
        }
        occ = seq_dir / "masks_occluder" / f"{name}.png"
        if occ.is_file():
            f["occluder"] = read_mask(occ)
        if i == 0:
            mm = np.array(Image.open(seq_dir / "depth" / f"{name}.png")).astype(np.float32)
            f["depth"] = mm / np.float32(1000.0)
        frames.append(f)
    return K, frames


def read_pose(path):
    return np.array([[float(x) for x in line.split()] for line in Path(path).read_text().splitlines()])
