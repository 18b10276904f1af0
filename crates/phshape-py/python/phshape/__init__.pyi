"""Type stubs of phshape (see the module docstring for an example)."""

from os import PathLike
from typing import Any, Dict, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike

class Result:
    """A reconstructed backbone."""

    @property
    def status(self) -> str:
        """``"converged"``, ``"not_converged"`` or ``"infeasible"`` (the CLI's statuses)."""
    @property
    def message(self) -> str:
        """Why, when not converged (empty otherwise)."""
    @property
    def arc_length(self) -> np.ndarray:
        """Arc lengths of the samples, mm, shape (samples,)."""
    @property
    def points(self) -> np.ndarray:
        """Samples uniform in arc length, mm, shape (samples, 3)."""
    @property
    def knot_points(self) -> np.ndarray:
        """Reconstructed knot positions, mm, shape (N + 1, 3)."""
    @property
    def knot_tangents(self) -> np.ndarray:
        """Reconstructed unit tangents at the knots, shape (N + 1, 3)."""
    @property
    def report(self) -> Dict[str, Any]:
        """iterations, max_constraint_residual, cost, solve_time_us, outliers (the names of the
        sensors that failed their residual test), sensors (one test per sensor) and more, as in
        the CLI's JSON report."""
    @property
    def std(self) -> Optional[np.ndarray]:
        """Per-sample 1-sigma position uncertainty per axis, mm, shape (samples, 3), from the
        Laplace posterior of the noise-aware estimate (the CLI's ``samples.std_mm``); None with
        ``exact=True``."""
    def at(self, arc_lengths: ArrayLike) -> np.ndarray:
        """Positions at the given arc lengths (mm, clamped to the backbone), shape (n, 3)."""

def reconstruct(
    segment_lengths: Sequence[float],
    positions: Optional[np.ndarray] = None,
    tangents: Optional[np.ndarray] = None,
    *,
    exact: bool = False,
    sigma_position_mm: Optional[float] = None,
    sigma_tangent_deg: Optional[float] = None,
    samples: int = 101,
) -> Result:
    """Reconstructs the backbone from segment lengths and any knot positions and tangents.

    ``positions`` and ``tangents`` have shape (N + 1, 3) or (N + 1, 2), float64, a NaN row
    for each unseen knot; row 0 is the base, whose position (if given) anchors the curve.
    The default noise-aware estimate weighs each measurement by its noise (1 mm, 2.5 degrees
    unless given); ``exact=True`` makes every measurement a hard constraint. Invalid input
    raises ``ValueError`` with the CLI's message; a solve that does not converge is a status.
    The GIL is released during the solve.
    """

class Tracker:
    """Frame-by-frame reconstruction, each solve warm-started from the last converged one."""

    def __init__(
        self,
        segment_lengths: Sequence[float],
        *,
        exact: bool = False,
        sigma_position_mm: Optional[float] = None,
        sigma_tangent_deg: Optional[float] = None,
        samples: int = 101,
        shape_tolerance_mm: float = 0.0,
    ) -> None:
        """``shape_tolerance_mm`` > 0 stops a frame once a Newton step moves no knot by more
        than it (fewer iterations with noisy sensors; the knots stay within a few tolerances
        of the fully converged ones)."""
    def update(self, positions: Optional[np.ndarray] = None, tangents: Optional[np.ndarray] = None) -> Result:
        """Reconstructs the next frame (arrays as for :func:`reconstruct`)."""

def load_pose(path: Union[str, PathLike]) -> Dict[str, Any]:
    """Reads a pose file of the elastica JSON schema into numpy arrays (NaN rows for unseen knots)."""

def imu_tangents(quaternions: ArrayLike, mounting_axis: ArrayLike, order: str = "wxyz") -> np.ndarray:
    """Tangents R(q) @ axis of IMUs reporting orientations (n, 4) in the given order."""
