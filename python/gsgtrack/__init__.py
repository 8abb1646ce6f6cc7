"""gsgtrack: 6-DoF tracking of an unknown object with online 3D Gaussians
and a geometric structure graph (GSGTrack, CVPR 2025), from Python.

The tracker, the runner, the g2o solver, the evaluation and the Lie groups
are the Rust crates of gsgtrack-rs, compiled into ``gsgtrack._native``:

- ``Tracker(K, width, height, config=None, overrides=None, prior=...)``:
  ``step(rgb, mask)`` returns each frame's ``cam_from_obj`` (4 x 4),
  ``last`` its record, ``finish()`` the ``Reconstruction``.
- Pair priors: ``SimulatedPrior.from_sequence(seq_dir)``, ``FilePrior(dir)``,
  or any callable ``prior(view_u, view_v) -> (points_u, points_v, conf_u,
  conf_v)``; the built-in priors are callable the same way.
- ``run(seq_dir, out_dir, ...)`` (``gsgtrack run``), ``solve_g2o(path)``
  (``gsgtrack solve-g2o --json``), ``evaluate(pred_dir, gt_dir)``
  (``gsgtrack eval --json``), ``resolve_config(config, overrides)``.
- ``gsgtrack.lie``: ``SO3``, ``SE3``, ``Sim3`` (tangent order translation
  first: ``(rho, phi)``, ``(rho, phi, sigma)``).

Conventions: OpenCV camera axes and intrinsics, poses named ``a_from_b``,
metres and radians.
"""

from . import lie
from ._native import (
    FilePrior,
    GsgtrackError,
    PriorError,
    Reconstruction,
    SimulatedPrior,
    Tracker,
    __version__,
    evaluate,
    resolve_config,
    run,
    solve_g2o,
)

__all__ = [
    "FilePrior",
    "GsgtrackError",
    "PriorError",
    "Reconstruction",
    "SimulatedPrior",
    "Tracker",
    "__version__",
    "evaluate",
    "lie",
    "resolve_config",
    "run",
    "solve_g2o",
]
