"""The tracker from Python against `gsgtrack run`, priors as callables,
and the errors bad input gets."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import gsgtrack
from conftest import FRAMES, cli, frame_names, read_frames, read_pose


def cli_poses(out, seq):
    return np.stack([read_pose(Path(out) / "poses" / f"{n}.txt") for n in frame_names(seq)])


def track(seq, config, prior):
    K, frames = read_frames(seq)
    h, w = frames[0]["mask"].shape
    t = gsgtrack.Tracker(K, w, h, config=str(config), prior=prior)
    poses = [t.step(**f) for f in frames]
    return t, np.stack(poses)


@pytest.fixture(scope="module")
def builtin(seq, config):
    """The built-in simulated prior, stepped frame by frame."""
    t, poses = track(seq, config, gsgtrack.SimulatedPrior.from_sequence(seq))
    return t, poses


def pose_of_json(p):
    w, x, y, z = p["quat_wxyz"]
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = p["translation"]
    return m


def test_step_equals_cli_online(builtin, cli_run, seq):
    _, poses = builtin
    run = json.loads((Path(cli_run) / "run.json").read_text())
    # The CLI's online poses (before the final refinement moved them).
    online = np.stack(
        [pose_of_json(r["online_cam_from_obj"] or r["cam_from_obj"]) for r in run["per_frame"]]
    )
    assert poses.shape == (FRAMES, 4, 4)
    assert np.allclose(poses, online, rtol=0, atol=1e-12), np.abs(poses - online).max()
    # And the tracker really moved the object (the test can fail).
    assert not np.allclose(online[0], online[-1])


def test_last_render_and_finish(builtin, cli_run, seq, tmp_path):
    t, poses = builtin
    last = t.last
    assert last["frame"] == FRAMES - 1
    assert np.array_equal(last["cam_from_obj"], poses[-1])
    assert last["status"] in ("tracked", "relocalised", "lost", "Tracked", "Relocalised", "Lost")
    assert "total" in last["seconds"] and last["gaussians"] > 0
    run = json.loads((Path(cli_run) / "run.json").read_text())
    ref = run["per_frame"][-1]
    assert last["keyframe"] == ref["keyframe"] and last["gaussians"] == ref["gaussians"]
    assert [p["keep"] for p in last["pruning"]] == [p["keep"] for p in ref["pruning"]]
    assert t.frames == FRAMES and np.array_equal(t.poses, poses)
    # The model rendered at the last pose lies on the last frame's mask.
    _, frames = read_frames(seq)
    r = t.render()
    assert r["rgb"].shape == (240, 320, 3) and r["alpha"].shape == (240, 320)
    on = r["alpha"] > 0.5
    mask = frames[-1]["mask"]
    assert (on & mask).sum() / (on | mask).sum() > 0.6
    # At a given pose: 15 cm to the side, the silhouette leaves the mask.
    aside = np.eye(4)
    aside[0, 3] = 0.15
    moved = t.render(aside @ poses[-1])["alpha"] > 0.5
    assert (moved & mask).sum() < 0.2 * (on & mask).sum()
    with pytest.raises(ValueError, match="cam_from_obj"):
        t.render(np.ones((4, 4)))
    rec = t.finish()
    assert rec.gaussians == run["gaussians"]
    # The final refinement moved the poses as the CLI's did, bit for bit
    # (the same floats, not merely close ones); the first is the gauge.
    ref = cli_poses(cli_run, seq)
    assert np.array_equal(rec.poses, ref), np.abs(rec.poses - ref).max()
    assert np.array_equal(rec.online_poses, poses)
    assert np.array_equal(rec.poses[0], poses[0])
    assert not np.array_equal(rec.poses[1:], poses[1:])
    assert rec.points.ndim == 2 and rec.points.shape[1] == 3 and len(rec.points) > 100
    assert rec.means.shape == (rec.gaussians, 3)
    rec.save_ply(tmp_path / "model.ply")
    head = (tmp_path / "model.ply").read_bytes()[:2000]
    assert head.startswith(b"ply") and f"element vertex {rec.gaussians}".encode() in head
    # The same model as the CLI's (the final refinement included).
    assert (tmp_path / "model.ply").read_bytes() == (Path(cli_run) / "model.ply").read_bytes()
    assert t.frames == FRAMES and np.array_equal(t.poses, poses)
    with pytest.raises(ValueError, match="finished"):
        t.step(np.zeros((240, 320, 3), np.uint8), np.ones((240, 320), bool))


def test_python_prior_wrapping_the_builtin_gives_the_same_poses(builtin, seq, config):
    _, ref = builtin
    sim = gsgtrack.SimulatedPrior.from_sequence(seq, config=str(config))
    seen = []

    def prior(view_u, view_v):
        seen.append((view_u["frame"], view_v["frame"]))
        out = sim(view_u, view_v)
        assert [a.dtype for a in out] == [np.float32] * 4
        return out

    _, poses = track(seq, config, prior)
    assert seen, "the Python prior was never called"
    assert np.array_equal(poses, ref), np.abs(poses - ref).max()


def test_view_dicts(seq, config):
    K, frames = read_frames(seq)
    views = []

    def prior(u, v):
        views.append(u)
        views.append(v)
        sim = gsgtrack.SimulatedPrior.from_sequence(seq, config=str(config))
        return sim(u, v)

    t = gsgtrack.Tracker(K, 320, 240, config=str(config), prior=prior)
    t.step(**frames[0])
    v = views[0]
    assert v["frame"] == 0
    h, w = v["mask"].shape
    assert (h, w) == (64, 64) and v["rgb"].shape == (h, w, 3) and v["rgb"].dtype == np.uint8
    assert v["rgb_float"].dtype == np.float32 and v["mask"].dtype == bool
    # uint8 = the float colours rounded (halves away from zero).
    diff = v["rgb"].astype(int) - np.round(v["rgb_float"] * 255).astype(int)
    assert np.abs(diff).max() <= 1 and (diff == 0).mean() > 0.99
    # The crop's K (OpenCV convention) is the frame's, cropped and scaled:
    # continuous coordinates u' = (u - x0) * s with u = u_cv + 0.5.
    c = v["crop"]
    s, x0, y0 = c["scale"], c["x0"], c["y0"]
    Kf = K.astype(np.float32).astype(np.float64)
    assert v["K"][0, 0] == pytest.approx(Kf[0, 0] * s, rel=1e-6)
    assert v["K"][0, 2] == pytest.approx((Kf[0, 2] + 0.5 - x0) * s - 0.5, rel=1e-6)
    assert v["K"][1, 2] == pytest.approx((Kf[1, 2] + 0.5 - y0) * s - 0.5, rel=1e-6)
    # The object is inside the crop's mask.
    assert v["mask"].mean() > 0.1


def test_a_prior_that_raises_or_returns_wrong_shapes(seq, config):
    K, frames = read_frames(seq)

    class Boom(Exception):
        pass

    def raising(u, v):
        raise Boom("no network here")

    t = gsgtrack.Tracker(K, 320, 240, config=str(config), prior=raising)
    with pytest.raises(gsgtrack.PriorError, match=r"pair \(0, 0\)") as e:
        t.step(**frames[0])
    assert isinstance(e.value.__cause__, Boom)

    def wrong(u, v):
        h, w = u["mask"].shape
        return (np.zeros((h, w, 2), np.float32), np.zeros((h, w, 3), np.float32),
                np.ones((h, w), np.float32), np.ones((h, w), np.float32))

    t = gsgtrack.Tracker(K, 320, 240, config=str(config), prior=wrong)
    with pytest.raises(gsgtrack.PriorError, match=r"points_u: expected an array of shape \(64, 64, 3\)") as e:
        t.step(**frames[0])
    assert isinstance(e.value.__cause__, ValueError)

    t = gsgtrack.Tracker(K, 320, 240, config=str(config), prior=lambda u, v: 3)
    with pytest.raises(gsgtrack.PriorError, match="expected a tuple"):
        t.step(**frames[0])


def test_bad_inputs_raise_value_error(seq, config):
    K, frames = read_frames(seq)
    sim = gsgtrack.SimulatedPrior.from_sequence(seq)
    f = frames[0]
    with pytest.raises(ValueError, match="K holds NaN"):
        gsgtrack.Tracker(np.full((3, 3), np.nan), 320, 240, prior=sim)
    with pytest.raises(ValueError, match="3 x 3"):
        gsgtrack.Tracker(np.eye(4), 320, 240, prior=sim)
    with pytest.raises(ValueError, match="focal"):
        gsgtrack.Tracker(np.diag([-1.0, 1.0, 1.0]), 320, 240, prior=sim)
    with pytest.raises(ValueError, match="prior"):
        gsgtrack.Tracker(K, 320, 240)
    with pytest.raises(ValueError, match="prior: expected"):
        gsgtrack.Tracker(K, 320, 240, prior=42)
    with pytest.raises(ValueError, match="tracking.nonsense"):
        gsgtrack.Tracker(K, 320, 240, prior=sim, overrides={"tracking.nonsense": 1})
    with pytest.raises(ValueError, match=r"overrides\['crop.size'\]"):
        gsgtrack.Tracker(K, 320, 240, prior=sim, overrides={"crop.size": {"w": 1}})
    t = gsgtrack.Tracker(K, 320, 240, config=str(config), prior=sim)
    with pytest.raises(ValueError, match=r"rgb: expected an array of shape \(240, 320, 3\).*int16"):
        t.step(f["rgb"].astype(np.int16), f["mask"])
    with pytest.raises(ValueError, match=r"rgb: expected .*got an array of shape \(240, 321, 3\) and dtype uint8"):
        t.step(np.zeros((240, 321, 3), np.uint8), f["mask"])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        t.step(f["rgb"].astype(np.float32), f["mask"])
    with pytest.raises(ValueError, match="mask: expected"):
        t.step(f["rgb"], f["mask"][:-1])
    with pytest.raises(ValueError, match="first frame needs"):
        t.step(f["rgb"])
    with pytest.raises(ValueError, match="depth holds NaN"):
        t.step(f["rgb"], f["mask"], depth=np.full((240, 320), np.nan, np.float32))
    # None of that consumed a frame.
    assert t.frames == 0


def test_masks_propagate_when_not_given(seq, config):
    K, frames = read_frames(seq)
    t = gsgtrack.Tracker(K, 320, 240, config=str(config),
                         prior=gsgtrack.SimulatedPrior.from_sequence(seq))
    t.step(**frames[0])
    pose = t.step(frames[1]["rgb"], depth=None, occluder=frames[1].get("occluder"))
    assert pose.shape == (4, 4) and np.isfinite(pose).all()
    assert t.last["frame"] == 1


def test_the_gil_is_released_during_step(seq, config):
    K, frames = read_frames(seq)

    def tracker():
        return gsgtrack.Tracker(K, 320, 240, config=str(config),
                                prior=gsgtrack.SimulatedPrior.from_sequence(seq))

    t = tracker()
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=count)
    th.start()
    spans = []
    busy = lambda: sum(b - a for a, b in spans)
    try:
        time.sleep(0.02)
        # Step frames until the steps have taken at least 0.3 s together
        # (a fresh tracker when the frames run out), so the check does not
        # depend on how fast this machine is.
        while busy() <= 0.3:
            for f in frames:
                t0 = time.perf_counter()
                t.step(**f)
                spans.append((t0, time.perf_counter()))
                if busy() > 0.3:
                    break
            else:
                t = tracker()
    finally:
        stop.set()
        th.join()
    # Ticks inside the steps only: between two steps a thread blocked on
    # the GIL gets a turn, inside a step it would not (the tracker runs no
    # Python bytecode there, so the 5 ms switch interval never fires).
    during = [x for x in ticks if any(a < x < b for a, b in spans)]
    assert busy() > 0.3, busy()
    assert len(during) > 0.3 * busy() / 0.0015, (len(during), busy(), len(spans))


def test_run_equals_cli_and_ctrl_c_keeps_a_checkpoint(cli_run, seq, config, tmp_path):
    out = tmp_path / "py"
    s = gsgtrack.run(seq, out, config=str(config))
    assert s["frames"] == FRAMES and s["fps"] > 0 and Path(s["run_json"]).is_file()
    assert np.array_equal(cli_poses(out, seq), cli_poses(cli_run, seq))

    # Ctrl-C in the middle: KeyboardInterrupt, a checkpoint kept, and
    # resume=True ends where an uninterrupted run ends.
    stopped = tmp_path / "stopped"
    code = (
        "import gsgtrack, sys\n"
        f"gsgtrack.run({str(seq)!r}, {str(stopped)!r}, config={str(config)!r})\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (stopped / "poses" / f"{frame_names(seq)[1]}.txt").is_file():
        assert p.poll() is None, p.stderr.read()
        assert time.time() < deadline
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode != 0
    assert "KeyboardInterrupt: interrupted before frame" in err, err
    assert (stopped / "checkpoint.bin").is_file() or any(stopped.glob("checkpoint*")), err
    done = len(list((stopped / "poses").glob("*.txt")))
    assert 2 <= done < FRAMES, done
    gsgtrack.run(seq, stopped, config=str(config), resume=True)
    assert np.array_equal(cli_poses(stopped, seq), cli_poses(cli_run, seq))


def test_run_errors(seq, tmp_path):
    with pytest.raises(ValueError, match="--prior must be"):
        gsgtrack.run(seq, tmp_path / "o", prior="dust3r")
    with pytest.raises((OSError, ValueError), match="nonexistent"):
        gsgtrack.run(tmp_path / "nonexistent", tmp_path / "o2")


def test_evaluate_equals_cli(gsgtrack_bin, cli_run, seq, tmp_path):
    from conftest import MUSTARD

    mine = gsgtrack.evaluate(cli_run, seq, model=MUSTARD, out=tmp_path / "report")
    r = cli(gsgtrack_bin, "eval", "--json", "--pred", cli_run, "--gt", seq, "--model", MUSTARD,
            "--out", tmp_path / "report_cli")
    theirs = json.loads(r.stdout)
    assert mine == theirs
    assert 0 <= mine["adds_auc_10cm"] <= 100 and "psnr" in mine
    assert (tmp_path / "report" / "index.html").is_file()


def test_file_prior_as_the_cli_and_as_a_callable(gsgtrack_bin, tmp_path):
    """Pairs from the real DUSt3R (crates/pipeline/tests/fixtures/dust3r):
    FilePrior given to the tracker, and called from Python, repeat
    `gsgtrack run --prior file:DIR`."""
    from conftest import REPO

    fx = REPO / "crates" / "pipeline" / "tests" / "fixtures" / "dust3r"
    out = tmp_path / "cli"
    cli(gsgtrack_bin, "run", "--quiet", "--config", fx / "run.toml", "--seq", fx,
        "--prior", f"file:{fx / 'pairs'}", "--out", out)
    ref = cli_poses(out, fx)
    prior = gsgtrack.FilePrior(fx / "pairs")
    # The CLI writes the poses after the final refinement: compare those.
    t, _ = track(fx, fx / "run.toml", prior)
    direct = t.finish().poses
    assert np.array_equal(direct, ref), np.abs(direct - ref).max()
    calls = []

    def wrapped(u, v):
        calls.append((u["frame"], v["frame"]))
        return prior(u, v)

    t, _ = track(fx, fx / "run.toml", wrapped)
    assert np.array_equal(t.finish().poses, ref)
    assert (0, 1) in calls
    with pytest.raises(gsgtrack.PriorError, match="does not exist"):
        gsgtrack.FilePrior(tmp_path / "no-such-folder")
