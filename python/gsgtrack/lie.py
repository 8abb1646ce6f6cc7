"""Lie groups SO(3), SE(3) and Sim(3) in float64 (gsgtrack-lie).

Tangent vectors put translation first: SE(3) ``(rho, phi)``, Sim(3)
``(rho, phi, sigma)`` with scale ``exp(sigma)``; SO(3) the rotation vector.
``exp``/``log`` are the true group exponential and logarithm (GTSAM 4.3's
``Pose3.Expmap([phi, rho])`` equals ``SE3.exp([rho, phi])``). ``a @ b`` is
``a.compose(b)``; ``act`` applies the transformation to a point (3,) or to
points (N, 3).
"""

from ._native import SE3, SO3, Sim3

__all__ = ["SE3", "SO3", "Sim3"]
