"""phshape: backbone shape reconstruction of soft and continuum manipulators.

A C2 chain of quintic Pythagorean-hodograph curves through what IMUs (knot tangents) and
camera markers (knot positions) saw, with exact segment lengths. numpy in, numpy out; all
lengths in millimetres. Knots are rows 0..N of the arrays, the base first; a row of NaN is an
unseen knot.

Example
-------
>>> import numpy as np, phshape
>>> r = 2 * 525 / np.pi                      # a quarter circle of 525 mm
>>> s = np.array([0.0, 175.0, 350.0, 525.0])
>>> markers = np.stack([r * np.sin(s / r), r * (1 - np.cos(s / r)), 0 * s], axis=1)
>>> shape = phshape.reconstruct([175.0] * 3, positions=markers, exact=True)
>>> shape.status
'converged'
>>> bool(np.allclose(shape.knot_points, markers, atol=1e-8))
True
"""

import json
from typing import Any, Dict

import numpy as np

from ._phshape import Result, Tracker, reconstruct

__all__ = ["reconstruct", "Result", "Tracker", "load_pose", "imu_tangents"]


def _rows(values, knots: int) -> np.ndarray:
    out = np.full((knots, 3), np.nan)
    if values is None:
        return out
    if len(values) != knots:
        raise ValueError(f"expected {knots} entries, one per knot, got {len(values)}")
    for k, v in enumerate(values):
        if v is not None:
            v = list(v)
            if len(v) not in (2, 3):
                raise ValueError(f"knot {k + 1}: expected [x, y, z] or [x, y], got {v}")
            out[k, : len(v)] = v
            if len(v) == 2:
                out[k, 2] = 0.0
    return out


def load_pose(path) -> Dict[str, Any]:
    """Reads a pose file of the JSON schema of ``shared/data/elastica/README.md``.

    Returns a dict with ``name``, ``segment_lengths`` (N,), ``positions`` and ``tangents``
    ((N + 1, 3), NaN rows where a knot was not seen) and, when the file has ground truth,
    ``truth_arc_length`` (M,) and ``truth_points`` (M, 3) from its ``centerline`` or ``stations``.
    """
    with open(path, encoding="utf-8") as f:
        pose = json.load(f)
    lengths = np.asarray(pose["segment_lengths"], dtype=float)
    knots = pose.get("knots", {})
    out = {
        "name": pose.get("name"),
        "segment_lengths": lengths,
        "positions": _rows(knots.get("position"), len(lengths) + 1),
        "tangents": _rows(knots.get("tangent"), len(lengths) + 1),
    }
    truth = pose.get("centerline") or pose.get("stations")
    if truth is not None:
        out["truth_arc_length"] = np.asarray(truth["arc_length"], dtype=float)
        out["truth_points"] = _rows(truth["position"], len(truth["arc_length"]))
    return out


def imu_tangents(quaternions, mounting_axis, order: str = "wxyz") -> np.ndarray:
    """Tangents ``R(q) @ axis`` of IMUs reporting orientations ``quaternions`` (n, 4).

    ``order`` is ``"wxyz"`` (scalar first) or ``"xyzw"``; rows of NaN stay NaN (a dropout).
    Quaternions whose norm is not 1 (within 1e-3) raise ``ValueError``.
    """
    q = np.asarray(quaternions, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"quaternions: expected shape (n, 4), got {q.shape}")
    if order == "xyzw":
        q = q[:, [3, 0, 1, 2]]
    elif order != "wxyz":
        raise ValueError(f"order: expected 'wxyz' or 'xyzw', got {order!r}")
    axis = np.asarray(mounting_axis, dtype=float)
    if axis.shape != (3,) or not np.linalg.norm(axis) > 0:
        raise ValueError(f"mounting_axis: expected a non-zero 3-vector, got {mounting_axis}")
    axis = axis / np.linalg.norm(axis)
    out = np.full((len(q), 3), np.nan)
    for i, (w, x, y, z) in enumerate(q):
        if np.isnan([w, x, y, z]).all():
            continue
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        if not abs(norm - 1.0) <= 1e-3:
            raise ValueError(f"quaternions[{i}]: norm {norm:.6f}, not 1")
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        rotation = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        out[i] = rotation @ axis
    return out
