"""The g2o solver against the CLI, and the Lie groups against GTSAM."""

import json
from pathlib import Path

import numpy as np
import pytest

import gsgtrack
from gsgtrack.lie import SE3, SO3, Sim3
from conftest import REPO, cli

G2O = REPO / "crates" / "graph" / "tests" / "fixtures"


@pytest.mark.parametrize("name,optimizer", [("tinyGrid3D.g2o", "lm"), ("w100_30.g2o", "gn")])
def test_solve_g2o_equals_cli(gsgtrack_bin, name, optimizer, tmp_path):
    mine = gsgtrack.solve_g2o(G2O / name, optimizer=optimizer, out=tmp_path / "out.g2o")
    r = cli(gsgtrack_bin, "solve-g2o", "--json", "--optimizer", optimizer, G2O / name,
            "--out", tmp_path / "cli.g2o")
    theirs = json.loads(r.stdout)
    timing = {k for k in theirs if "seconds" in k}
    assert "solve_seconds" in timing
    strip = lambda d: {k: v for k, v in d.items() if k not in timing and k != "out"}
    assert strip(mine) == strip(theirs)
    assert mine["final_error"] < mine["initial_error"] and mine["iterations"] >= 1
    assert (tmp_path / "out.g2o").read_bytes() == (tmp_path / "cli.g2o").read_bytes()


def test_solve_g2o_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        gsgtrack.solve_g2o(tmp_path / "none.g2o")
    bad = tmp_path / "bad.g2o"
    bad.write_text("VERTEX_SE3:QUAT 0 nan 0 0 0 0 0 1\n")
    with pytest.raises(ValueError, match="bad.g2o"):
        gsgtrack.solve_g2o(bad)
    with pytest.raises(ValueError, match="optimizer"):
        gsgtrack.solve_g2o(G2O / "tinyGrid3D.g2o", optimizer="dogleg")


rng = np.random.default_rng(7)
CASES = [rng.normal(size=6) * s for s in (1e-9, 0.1, 1.0, 3.0)] + [np.r_[0.3, -0.2, 0.1, np.pi - 1e-6, 0, 0]]


@pytest.fixture(scope="module")
def gtsam():
    return pytest.importorskip("gtsam") if __import__("os").environ.get("CI") != "true" else __import__("gtsam")


@pytest.mark.parametrize("xi", CASES)
def test_se3_against_gtsam(gtsam, xi):
    rho, phi = xi[:3], xi[3:]
    ours = SE3.exp(xi)
    theirs = gtsam.Pose3.Expmap(np.r_[phi, rho])
    np.testing.assert_allclose(ours.matrix(), theirs.matrix(), atol=1e-12)
    np.testing.assert_allclose(ours.log(), np.r_[gtsam.Pose3.Logmap(theirs)[3:], gtsam.Pose3.Logmap(theirs)[:3]], atol=1e-8)
    other = SE3.exp(rng.normal(size=6))
    o_g = gtsam.Pose3(other.matrix())
    np.testing.assert_allclose((ours @ other).matrix(), theirs.compose(o_g).matrix(), atol=1e-12)
    np.testing.assert_allclose(ours.inverse().matrix(), theirs.inverse().matrix(), atol=1e-12)
    p = rng.normal(size=(5, 3))
    np.testing.assert_allclose(ours.act(p), [theirs.transformFrom(q) for q in p], atol=1e-12)
    np.testing.assert_allclose(ours.act(p[0]), theirs.transformFrom(p[0]), atol=1e-12)
    # Round trips.
    np.testing.assert_allclose(SE3.exp(ours.log()).matrix(), ours.matrix(), atol=1e-12)
    np.testing.assert_allclose(SE3.from_matrix(ours.matrix()).matrix(), ours.matrix(), atol=1e-15)
    np.testing.assert_allclose(ours.rotation.matrix(), ours.matrix()[:3, :3], atol=0)
    np.testing.assert_allclose(ours.translation, ours.matrix()[:3, 3], atol=0)


@pytest.mark.parametrize("xi", CASES)
def test_so3_against_gtsam(gtsam, xi):
    phi = xi[3:]
    ours = SO3.exp(phi)
    theirs = gtsam.Rot3.Expmap(phi)
    np.testing.assert_allclose(ours.matrix(), theirs.matrix(), atol=1e-12)
    np.testing.assert_allclose(ours.log(), gtsam.Rot3.Logmap(theirs), atol=1e-8)
    np.testing.assert_allclose(ours.angle(), np.linalg.norm(gtsam.Rot3.Logmap(theirs)), atol=1e-8)
    q = ours.quat_wxyz()
    tq = theirs.toQuaternion()
    assert abs(abs(np.dot(q, [tq.w(), tq.x(), tq.y(), tq.z()])) - 1) < 1e-12
    np.testing.assert_allclose(SO3.from_quat_wxyz(q).matrix(), ours.matrix(), atol=1e-12)
    p = rng.normal(size=3)
    np.testing.assert_allclose(ours.act(p), theirs.rotate(p), atol=1e-12)


@pytest.mark.parametrize("xi", CASES)
def test_sim3_against_gtsam(gtsam, xi):
    sigma = 0.3 * xi[0]
    tangent = np.r_[xi, sigma]
    ours = Sim3.exp(tangent)
    theirs = gtsam.Similarity3.Expmap(np.r_[xi[3:], xi[:3], sigma])
    assert ours.scale == pytest.approx(theirs.scale(), rel=1e-12)
    p = rng.normal(size=(4, 3))
    np.testing.assert_allclose(ours.act(p), [theirs.transformFrom(q) for q in p], atol=1e-10)
    np.testing.assert_allclose(Sim3.exp(ours.log()).matrix(), ours.matrix(), atol=1e-10)
    np.testing.assert_allclose((ours @ ours.inverse()).matrix(), np.eye(4), atol=1e-12)


def test_lie_bad_input():
    with pytest.raises(ValueError, match="6 numbers"):
        SE3.exp([1, 2, 3])
    with pytest.raises(ValueError, match="NaN"):
        SE3.exp([0, 0, 0, np.nan, 0, 0])
    with pytest.raises(ValueError):
        SE3.from_matrix(np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        SE3.identity().act(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        SO3.from_quat_wxyz([0, 0, 0, 0])
    with pytest.raises(ValueError):
        Sim3.from_matrix(np.diag([1.0, 1.0, 1.0, 0.0]))
    with pytest.raises(TypeError):
        SE3.identity() @ SO3.identity()
