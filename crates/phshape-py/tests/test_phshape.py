"""phshape from Python: the same results as the CLI, NaN masks, clear errors, tracking."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import phshape

ROOT = pathlib.Path(__file__).resolve().parents[3]
ELASTICA = pathlib.Path(os.environ.get("PHSHAPE_ELASTICA_DIR", ROOT.parent / "shared" / "data" / "elastica"))
POSES = sorted(ELASTICA.glob("*.json"))


def cli(*args):
    binary = os.environ.get("PHSHAPE_BIN", str(ROOT / "target" / "debug" / "phshape"))
    out = subprocess.run([binary, *args], capture_output=True, text=True, check=False)
    return json.loads(out.stdout)


def test_the_public_poses_are_there():
    assert len(POSES) >= 8, f"ground truth not found in {ELASTICA}"


@pytest.mark.parametrize("path", POSES, ids=lambda p: p.stem)
@pytest.mark.parametrize("positions,tangents", [("all", "none"), ("none", "all"), ("all", "all")])
def test_results_equal_the_cli(path, positions, tangents):
    pose = phshape.load_pose(path)
    p = pose["positions"] if positions == "all" else None
    t = pose["tangents"] if tangents == "all" else None
    result = phshape.reconstruct(pose["segment_lengths"], positions=p, tangents=t)
    expected = cli("reconstruct", str(path), "--positions", positions, "--tangents", tangents)
    assert result.status == expected["status"]
    assert np.abs(result.points - np.array(expected["samples"]["position"])).max() < 1e-9
    assert np.abs(result.arc_length - np.array(expected["samples"]["arc_length"])).max() < 1e-9
    assert np.abs(result.knot_tangents - np.array(expected["knots"]["tangent"])).max() < 1e-9
    assert set(expected["report"]) <= set(result.report) | {"solve_time_us"}


def test_nan_rows_are_unseen_knots():
    path = ELASTICA / "planar_c_pos.json"
    pose = phshape.load_pose(path)
    positions = pose["positions"].copy()
    positions[2] = np.nan
    masked = phshape.reconstruct(pose["segment_lengths"], positions=positions, tangents=pose["tangents"])
    expected = cli("reconstruct", str(path), "--positions", "1,2,4")
    assert np.abs(masked.points - np.array(expected["samples"]["position"])).max() < 1e-9
    # Planar (n, 2) arrays are accepted.
    planar = phshape.reconstruct(pose["segment_lengths"], positions=pose["positions"][:, :2])
    assert planar.status == "converged"
    assert np.abs(planar.points[:, 2]).max() == 0.0


def test_bad_input_raises_value_error_with_the_cli_message():
    lengths = [175.0] * 3
    with pytest.raises(ValueError, match=r"positions: expected shape \(4, 3\) or \(4, 2\)"):
        phshape.reconstruct(lengths, positions=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"segment 2: length -1 mm is not a positive finite number"):
        phshape.reconstruct([175.0, -1.0])
    with pytest.raises(ValueError, match=r"knot 2: tangent \[0.0, 0.0, 0.0\] has no direction"):
        phshape.reconstruct(lengths, tangents=np.array([[1, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]], dtype=float))
    with pytest.raises(ValueError, match=r"a row is all NaN"):
        phshape.reconstruct(lengths, positions=np.array([[0, 0, 0], [np.nan, 1, 0], [350, 0, 0], [525, 0, 0]], dtype=float))
    with pytest.raises(ValueError, match="sigma_position_mm"):
        phshape.reconstruct(lengths, sigma_position_mm=0.0)
    with pytest.raises(ValueError, match="norm"):
        phshape.imu_tangents([[0.0, 0.0, 0.0, 0.0]], [0, 0, 1])


def test_at_evaluates_anywhere_and_samples_are_uniform():
    pose = phshape.load_pose(ELASTICA / "spatial_helix.json")
    result = phshape.reconstruct(pose["segment_lengths"], tangents=pose["tangents"], samples=11)
    assert result.points.shape == (11, 3) and result.arc_length.shape == (11,)
    assert np.allclose(np.diff(result.arc_length), 52.5)
    assert np.allclose(result.at(result.arc_length), result.points, atol=1e-9)
    assert np.allclose(result.at([525.0])[0], result.knot_points[-1], atol=1e-9)
    # The noise-aware estimate's 1-sigma spread, as the CLI reports it; none when exact.
    expected = cli("reconstruct", str(ELASTICA / "spatial_helix.json"), "--positions", "none", "--samples", "11")
    assert result.std.shape == (11, 3)
    assert np.abs(result.std - np.array(expected["samples"]["std_mm"])).max() < 1e-6
    assert np.all(result.std[0] == 0.0) and np.all(result.std[-1] > 0.0)
    assert result.report["outliers"] == expected["report"]["outliers"] == []
    assert len(result.report["sensors"]) == len(expected["report"]["sensors"]) == 4
    exact = phshape.reconstruct(pose["segment_lengths"], tangents=pose["tangents"], exact=True)
    assert exact.std is None


def test_imu_tangents_follow_the_material_frames():
    path = ELASTICA / "spatial_two_plane.json"
    raw = json.loads(path.read_text())
    q = np.array(raw["knots"]["orientation_wxyz"])
    tangents = phshape.imu_tangents(q, [0, 0, 1])
    assert np.abs(tangents - np.array(raw["knots"]["tangent"])).max() < 0.01
    xyzw = phshape.imu_tangents(q[:, [1, 2, 3, 0]], [0, 0, 1], order="xyzw")
    assert np.allclose(tangents, xyzw)


def test_a_tracker_follows_a_moving_arm():
    tracker = phshape.Tracker([175.0] * 3, samples=21)
    s = np.array([0.0, 175.0, 350.0, 525.0])
    previous = None
    for frame in range(30):
        r = 350.0 + 10.0 * frame
        positions = np.stack([r * np.sin(s / r), r * (1 - np.cos(s / r)), 0 * s], axis=1)
        tangents = np.stack([np.cos(s / r), np.sin(s / r), 0 * s], axis=1)
        if frame % 3 == 1:
            positions[2] = np.nan  # an occluded marker
        result = tracker.update(positions, tangents)
        assert result.status == "converged"
        if previous is not None:
            assert np.abs(result.points - previous).max() < 15.0
        previous = result.points


def test_a_shape_tolerance_keeps_the_tracked_shape():
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 525.0, 13)
    strict = phshape.Tracker([525.0 / 12] * 12, samples=21)
    loose = phshape.Tracker([525.0 / 12] * 12, samples=21, shape_tolerance_mm=0.01)
    for frame in range(10):
        r = 350.0 + 5.0 * frame
        tangents = np.stack([np.cos(s / r), np.sin(s / r), 0 * s], axis=1)
        tangents += rng.normal(0.0, 0.04, tangents.shape)
        a, b = strict.update(None, tangents), loose.update(None, tangents)
        assert a.status == b.status == "converged"
        assert np.abs(a.points - b.points).max() < 0.2
    with pytest.raises(ValueError, match="shape_tolerance_mm"):
        phshape.Tracker([100.0] * 3, shape_tolerance_mm=-1.0)


def test_the_docstring_example_runs():
    import doctest

    failures, tried = doctest.testmod(phshape)
    assert tried > 0 and failures == 0
