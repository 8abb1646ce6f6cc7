"""Type stubs of gsgtrack's compiled core (re-exported by ``gsgtrack`` and
``gsgtrack.lie``)."""

from os import PathLike
from typing import Any, Callable, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]
_Overrides = dict[str, Union[bool, int, float, str, Sequence[Any]]]
_Array = npt.NDArray[Any]

__version__: str

class GsgtrackError(RuntimeError):
    """A failure inside gsgtrack that is not a bad argument."""

class PriorError(RuntimeError):
    """The pair prior failed; a Python prior's own exception is the ``__cause__``."""

class Crop(TypedDict):
    x0: float
    """Left edge in the full frame (continuous pixel coordinates)."""
    y0: float
    """Top edge in the full frame."""
    scale: float
    """Crop pixels per frame pixel."""
    width: int
    height: int

class ViewDict(TypedDict):
    """One view of a pair, as a prior receives it (the frame's crop at the
    working size, ``crop.size`` in the configuration)."""

    frame: int
    rgb: npt.NDArray[np.uint8]
    """H x W x 3."""
    rgb_float: npt.NDArray[np.float32]
    """H x W x 3 in [0, 1]: the colours the tracker itself uses."""
    mask: npt.NDArray[np.bool_]
    """H x W, the object's visible part."""
    occluder: Optional[npt.NDArray[np.bool_]]
    """H x W, a hand or tool that may hide the object, when the frame has one."""
    K: npt.NDArray[np.float64]
    """3 x 3 intrinsics of the crop, OpenCV convention (pixel centres at integers)."""
    crop: Crop

Prediction = Tuple[
    npt.NDArray[np.float32],
    npt.NDArray[np.float32],
    npt.NDArray[np.float32],
    npt.NDArray[np.float32],
]
"""``(points_u, points_v, conf_u, conf_v)``: both pointmaps (H x W x 3) in view
u's camera frame up to one unknown scale, and their confidences (H x W, >= 1)."""

PriorCallable = Callable[[ViewDict, ViewDict], Prediction]

class SimulatedPrior:
    """The simulated DUSt3R-like prior of a synthetic sequence (its ground
    truth with the configured profile's noise and failures); callable as
    ``prior(view_u, view_v)``."""

    @staticmethod
    def from_sequence(
        seq_dir: _Path, config: Optional[_Path] = None, overrides: Optional[_Overrides] = None
    ) -> "SimulatedPrior": ...
    def __call__(self, view_u: ViewDict, view_v: ViewDict) -> Prediction: ...

class FilePrior:
    """Pairs computed offline (``scripts/dust3r_pairs.py``) in ``dir``;
    callable as ``prior(view_u, view_v)``."""

    def __init__(self, dir: _Path) -> None: ...
    def __call__(self, view_u: ViewDict, view_v: ViewDict) -> Prediction: ...

class Reconstruction:
    """What tracking built (``Tracker.finish()``)."""

    points: npt.NDArray[np.float64]
    """The fused point cloud of the keyframes' optimised depths, N x 3, object frame."""
    means: npt.NDArray[np.float32]
    """The Gaussians' centres, N x 3, object frame."""
    gaussians: int
    diameter: float
    """The object's diameter estimate, metres."""
    poses: npt.NDArray[np.float64]
    """Every frame's cam_from_obj, N x 4 x 4."""
    results: list[dict[str, Any]]
    """Every frame's record (as ``Tracker.last``)."""
    def save_ply(self, path: _Path) -> None:
        """The 3DGS model as a PLY (3DGS viewers' layout)."""
    def save_points_ply(self, path: _Path) -> None:
        """The fused point cloud as a PLY."""

class Tracker:
    """The online tracker, one frame at a time.

    ``K``: 3 x 3 intrinsics (OpenCV convention; read in single precision as
    the CLI reads ``cam_K.txt``). ``config``: a TOML path (None: defaults).
    ``overrides``: dotted keys as ``--set``. ``prior``: ``SimulatedPrior``,
    ``FilePrior`` or any callable ``prior(view_u, view_v) -> Prediction``.
    """

    def __init__(
        self,
        K: npt.ArrayLike,
        width: int,
        height: int,
        config: Optional[_Path] = None,
        overrides: Optional[_Overrides] = None,
        prior: Union[SimulatedPrior, FilePrior, PriorCallable, None] = None,
    ) -> None: ...
    def step(
        self,
        rgb: _Array,
        mask: Optional[_Array] = None,
        depth: Optional[_Array] = None,
        occluder: Optional[_Array] = None,
    ) -> npt.NDArray[np.float64]:
        """Tracks the next frame; returns its cam_from_obj (4 x 4).

        rgb: H x W x 3 uint8 (or float32 in [0, 1]); mask: H x W bool
        (required on the first frame; None later: propagated from the
        model); depth: H x W metres (the first frame's, when
        scale.source = "first_frame_depth"); occluder: H x W bool."""
    @property
    def last(self) -> Optional[dict[str, Any]]:
        """The last frame's record: frame, status, keyframe, seconds,
        pruning, gaussians, the poses as 4 x 4 arrays, ..."""
    @property
    def frames(self) -> int: ...
    @property
    def poses(self) -> npt.NDArray[np.float64]:
        """N x 4 x 4, every frame so far."""
    @property
    def config(self) -> str:
        """The configuration in use, TOML."""
    def render(self, cam_from_obj: Optional[npt.ArrayLike] = None) -> dict[str, npt.NDArray[np.float32]]:
        """The model through the full camera at cam_from_obj (None: the last
        pose): rgb (H x W x 3), alpha (H x W), depth (H x W, sum w_i z_i)."""
    def finish(self, refine: bool = True) -> Reconstruction:
        """Ends tracking (after the final refinement when refine)."""

def run(
    seq_dir: _Path,
    out_dir: _Path,
    config: Optional[_Path] = None,
    overrides: Optional[_Overrides] = None,
    prior: str = "simulated",
    frames: Optional[int] = None,
    resume: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """``gsgtrack run --seq SEQ --out OUT``; returns frames, fps, keyframes,
    propagated_mask_iou, pruner_scores, out_dir, run_json. Ctrl-C keeps a
    checkpoint (resume=True goes on) and raises KeyboardInterrupt."""

def solve_g2o(
    path: _Path,
    optimizer: str = "lm",
    init: str = "file",
    max_iterations: int = 100,
    gtsam_prior: bool = True,
    out: Optional[_Path] = None,
    nearest_pd_information: bool = False,
) -> dict[str, Any]:
    """``gsgtrack solve-g2o --json``: initial_error, final_error,
    iterations, solve_seconds, ..."""

def evaluate(
    pred_dir: _Path,
    gt_dir: _Path,
    model: Optional[_Path] = None,
    model_scale: float = 1.0,
    out: Optional[_Path] = None,
    align: bool = True,
    auc_max: float = 0.3,
    masked: bool = True,
) -> dict[str, Any]:
    """``gsgtrack eval --json``'s summary (adds_auc_10cm, add_auc_10cm,
    mean_rotation_error_deg, psnr, ssim, ...)."""

def resolve_config(config: Optional[_Path] = None, overrides: Optional[_Overrides] = None) -> str:
    """The configuration (defaults or file, with overrides) as TOML."""

class SO3:
    """A rotation. Tangent: the rotation vector (3,)."""

    @staticmethod
    def identity() -> "SO3": ...
    @staticmethod
    def exp(xi: npt.ArrayLike) -> "SO3": ...
    @staticmethod
    def from_matrix(m: npt.ArrayLike) -> "SO3": ...
    @staticmethod
    def from_quat_wxyz(q: npt.ArrayLike) -> "SO3": ...
    def log(self) -> npt.NDArray[np.float64]: ...
    def compose(self, other: "SO3") -> "SO3": ...
    def __matmul__(self, other: "SO3") -> "SO3": ...
    def inverse(self) -> "SO3": ...
    def act(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]: ...
    def matrix(self) -> npt.NDArray[np.float64]: ...
    def quat_wxyz(self) -> npt.NDArray[np.float64]: ...
    def angle(self) -> float: ...

class SE3:
    """A rigid transformation p -> R p + t. Tangent (rho, phi) (6,),
    translation first."""

    @staticmethod
    def identity() -> "SE3": ...
    @staticmethod
    def exp(xi: npt.ArrayLike) -> "SE3": ...
    @staticmethod
    def from_matrix(m: npt.ArrayLike) -> "SE3": ...
    def log(self) -> npt.NDArray[np.float64]: ...
    def compose(self, other: "SE3") -> "SE3": ...
    def __matmul__(self, other: "SE3") -> "SE3": ...
    def inverse(self) -> "SE3": ...
    def act(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]: ...
    def matrix(self) -> npt.NDArray[np.float64]: ...
    def adjoint(self) -> npt.NDArray[np.float64]: ...
    @property
    def rotation(self) -> SO3: ...
    @property
    def translation(self) -> npt.NDArray[np.float64]: ...

class Sim3:
    """A similarity p -> s R p + t. Tangent (rho, phi, sigma) (7,), s = exp(sigma);
    matrix [[s R, t], [0, 1]]."""

    @staticmethod
    def identity() -> "Sim3": ...
    @staticmethod
    def exp(xi: npt.ArrayLike) -> "Sim3": ...
    @staticmethod
    def from_matrix(m: npt.ArrayLike) -> "Sim3": ...
    def log(self) -> npt.NDArray[np.float64]: ...
    def compose(self, other: "Sim3") -> "Sim3": ...
    def __matmul__(self, other: "Sim3") -> "Sim3": ...
    def inverse(self) -> "Sim3": ...
    def act(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]: ...
    def matrix(self) -> npt.NDArray[np.float64]: ...
    @property
    def rotation(self) -> SO3: ...
    @property
    def translation(self) -> npt.NDArray[np.float64]: ...
    @property
    def scale(self) -> float: ...
