"""Inverse kinematics: exact residual Jacobians, every table row met, honest failures, results and files."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from pedcert.errors import InputError, SolverError
from pedcert.posture import (
    SCALE_GROUPS,
    Pedestrian,
    PostureInputError,
    PostureResult,
    TargetsNotMetError,
    load_posture,
    posture_table,
    posture_targets,
    read_targets_csv,
    solve_posture,
)
from pedcert.posture.solver import _Problem

TOL_MM, TOL_DEG = 2.0, 0.5


@pytest.fixture(scope="module")
def pedestrian() -> Pedestrian:
    return Pedestrian.load()


@pytest.fixture(scope="module")
def all_rows(pedestrian) -> dict[str, PostureResult]:
    return {row.label: solve_posture(row, pedestrian) for row in posture_table()}


@pytest.fixture(scope="module")
def reference(all_rows) -> PostureResult:
    return all_rows["THUMS posture 3"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_residual_jacobian_matches_finite_differences(pedestrian, seed):
    rng = np.random.default_rng(seed)
    targets = posture_table()[seed * 5]
    problem = _Problem(pedestrian, targets, tuple(SCALE_GROUPS), 1.0)
    q = pedestrian.neutral()
    q[7:] = rng.uniform(
        0.6 * problem.lower[6:] + 0.4 * problem.upper[6:], 0.4 * problem.lower[6:] + 0.6 * problem.upper[6:]
    )
    q[:3] += rng.normal(scale=0.05, size=3)
    q[3:7] = pin.Quaternion(pin.exp3(rng.normal(scale=0.2, size=3))).coeffs()
    scales = rng.uniform(0.93, 1.07, size=len(SCALE_GROUPS))
    _, jac = problem.evaluate(q, scales)
    h = 1e-6
    fd = np.zeros_like(jac)
    for i in range(jac.shape[1]):
        if i < problem.nv:
            d = np.zeros(problem.nv)
            d[i] = h
            plus = problem.evaluate(pin.integrate(problem.model, q, d), scales, jacobian=False)[0]
            minus = problem.evaluate(pin.integrate(problem.model, q, -d), scales, jacobian=False)[0]
        else:
            sp, sm = scales.copy(), scales.copy()
            sp[i - problem.nv] += h
            sm[i - problem.nv] -= h
            plus = problem.evaluate(q, sp, jacobian=False)[0]
            minus = problem.evaluate(q, sm, jacobian=False)[0]
        fd[:, i] = (plus - minus) / (2 * h)
    scale = np.maximum(1.0, np.abs(fd))
    worst = np.unravel_index(np.argmax(np.abs(jac - fd) / scale), jac.shape)
    assert np.max(np.abs(jac - fd) / scale) < 1e-6, f"{seed=}: row {worst[0]}, column {worst[1]}"


def test_every_row_of_the_table_is_met(all_rows):
    assert len(all_rows) == 14
    for label, result in all_rows.items():
        assert result.worst_length_mm <= TOL_MM, f"{label}: {result.worst_length_mm=:.3f}"
        assert result.worst_angle_deg <= TOL_DEG, f"{label}: {result.worst_angle_deg=:.3f}"
        recomputed = result.verify()
        assert set(recomputed) == set(result.targets.values), label
        for group, factor in result.scale_factors.items():
            assert 0.92 - 1e-12 <= factor <= 1.08 + 1e-12, f"{label}: {group}={factor}"


def test_placement_and_natural_stance(all_rows, pedestrian):
    for label, result in all_rows.items():
        m = {k: np.array(v) for k, v in result.landmarks_mm.items()}
        np.testing.assert_allclose([m["heel_R"][2], m["heel_L"][2]], 0.0, atol=1e-3, err_msg=label)
        np.testing.assert_allclose(m["AC"][:2], 0.0, atol=1e-3, err_msg=label)
        assert m["sole_R"][2] == pytest.approx(0.0, abs=1e-3) and m["sole_L"][2] == pytest.approx(
            0.0, abs=1e-3
        )
        assert m["heel_R"][0] < m["heel_L"][0], f"{label}: the right leg must be the rear leg"
        for side in "RL":
            assert abs(m[f"elbow_{side}"][1] - m[f"shoulder_{side}"][1]) < 10.0, (
                f"{label}: arm {side} abducted"
            )
            assert abs(m[f"M{side}"][1] - m[f"AC_{side}"][1]) < 10.0, f"{label}: foot {side} off hip width"
        model, data = result.pedestrian.model, result.pedestrian.data
        pin.framesForwardKinematics(model, data, result.q)
        pelvis_up = data.oMf[model.getFrameId("middle_pelvis")].rotation[:, 1]
        assert math.degrees(math.acos(pelvis_up[2])) < 3.0, f"{label}: pelvis not level"
        for joint, angle in result.joint_angles_deg.items():
            j = model.getJointId(joint)
            lo, hi = (
                np.degrees(model.lowerPositionLimit[model.joints[j].idx_q]),
                np.degrees(model.upperPositionLimit[model.joints[j].idx_q]),
            )
            assert lo - 1e-9 <= angle <= hi + 1e-9, (
                f"{label}: {joint}={angle:.2f} outside [{lo:.0f}, {hi:.0f}]"
            )


def test_result_q_is_read_only(reference):
    with pytest.raises(ValueError, match="read-only"):
        reference.q[0] = 1.0
    assert reference.pedestrian.model.nq == reference.q.shape[0]


def test_warm_start_converges_in_fewer_iterations(reference, pedestrian):
    again = solve_posture(reference.targets.with_values(T=100.0), pedestrian, warm_start=reference)
    assert again.residual("T").achieved == pytest.approx(100.0, abs=TOL_DEG)
    assert again.iterations < reference.iterations


@pytest.mark.parametrize(
    ("change", "target", "shortfall"),
    [({"G": 200.0}, "G", 20.0), ({"AC_z": 500.0}, "AC_z", 100.0), ({"V": 20.0}, "V", 100.0)],
)
def test_unreachable_targets_raise_naming_target_and_shortfall(pedestrian, change, target, shortfall):
    targets = posture_targets("THUMS", 3).with_values(**change)
    with pytest.raises(TargetsNotMetError) as info:
        solve_posture(targets, pedestrian)
    error = info.value
    assert isinstance(error, SolverError)
    assert target in error.shortfalls, f"{error.shortfalls=}"
    _, _, residual = error.shortfalls[target]
    assert abs(residual) >= shortfall * 0.5
    message = str(error)
    assert f"{target} (" in message and "off by" in message and "requested" in message
    assert isinstance(error.result, PostureResult) and not error.result.ok
    if target == "G":  # the knee cannot hyperextend: the message says which limit binds
        assert "right_knee_Z at lower limit 0 deg" in message
        assert message.index("G (") < message.index("P ("), "the worst miss comes first"


def test_fixed_scale_factors_are_honoured_and_reported(pedestrian):
    targets = posture_targets("THUMS", 3)
    with pytest.raises(TargetsNotMetError, match=r"HC_z \(HC height\)") as info:
        solve_posture(targets, pedestrian, fixed_scale_factors=dict.fromkeys(SCALE_GROUPS, 1.0))
    assert "fixed scale factors" in str(info.value)
    partial = solve_posture(targets, pedestrian, fixed_scale_factors={"neck": 1.0})
    assert partial.scale_factors["neck"] == 1.0
    with pytest.raises(PostureInputError, match="unknown scale group"):
        solve_posture(targets, pedestrian, fixed_scale_factors={"arm": 1.0})


def test_missing_column_and_bad_cells_are_named(tmp_path):
    table = tmp_path / "mine.csv"
    table.write_text(
        "model,posture,P,AC_z,K,M,G,H,PR_x,T,U,V,W,HC_x\nmine,1,316,931,87,103,166,177,216,98,70,144,162,48\n"
    )
    with pytest.raises(PostureInputError, match=r"missing target column\(s\) \['HC_z'\]") as info:
        read_targets_csv(table)
    assert isinstance(info.value, InputError)
    table.write_text(
        "P,AC_z,K,M,G,H,PR_x,T,U,V,W,HC_x,HC_z\n316,931,87,103,166,177,216,98,70,abc,162,48,1681\n"
    )
    with pytest.raises(PostureInputError, match=r"row 2, column V: 'abc'"):
        read_targets_csv(table)
    with pytest.raises(PostureInputError, match="available ids are 1 to 11"):
        posture_targets("THUMS", 99)
    with pytest.raises(PostureInputError, match="choose one of"):
        posture_targets("HIII", 3)


def test_json_round_trip_rebuilds_the_scaled_pedestrian(reference, tmp_path):
    path = reference.save_json(tmp_path / "posture.json")
    doc = json.loads(path.read_text())
    assert doc["pedestrian"]["scale_factors"] == reference.scale_factors
    assert set(doc["targets"]) == set(reference.targets.values)
    loaded = load_posture(path)
    assert loaded.scale_factors == reference.scale_factors
    np.testing.assert_array_equal(loaded.q, reference.q)
    for name, position in reference.landmarks_mm.items():
        np.testing.assert_allclose(loaded.landmarks_mm[name], position, atol=1e-9, err_msg=name)
    prims = {p.name: p for p in reference.pedestrian.collision_primitives}
    for p in loaded.pedestrian.collision_primitives:
        assert p.length == pytest.approx(prims[p.name].length) and p.frame_id == prims[p.name].frame_id
    loaded.verify()
    csv_path = reference.save_landmarks_csv(tmp_path / "landmarks.csv")
    lines = csv_path.read_text().splitlines()
    assert lines[0] == "landmark,x_mm,y_mm,z_mm,body_joint,definition" and len(lines) == 24
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(PostureInputError, match="not a pedcert posture file"):
        load_posture(tmp_path / "bad.json")


def test_table_lists_every_target(reference):
    table = reference.table()
    for name in reference.targets.values:
        assert f"\n{name} " in table
    assert "all targets met" in table and "segment scale factors" in table


@pytest.mark.parametrize("label", ["THUMS posture 3", "GHBMC posture 1"])
def test_converges_from_the_neutral_standing_posture(pedestrian, label):
    row = next(r for r in posture_table() if r.label == label)
    result = solve_posture(row, pedestrian, warm_start=pedestrian.neutral())
    assert result.ok, result.table()
