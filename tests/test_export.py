"""Real-flight export: CSVs parsed back and compared with the plan, YAML, atomicity, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from cdeform_env.common.errors import ExportError
from cdeform_env.outputs.export.crazyswarm import export_scenario
from cdeform_env.outputs.export.polynomials import HEADER, fit_plan, read_trajectory_csv
from cdeform_env.planner.scenario import Scenario, load_scenario

EXPECTED_HEADER = (
    "Duration,x^0,x^1,x^2,x^3,x^4,x^5,x^6,x^7,y^0,y^1,y^2,y^3,y^4,y^5,y^6,y^7,"
    "z^0,z^1,z^2,z^3,z^4,z^5,z^6,z^7,yaw^0,yaw^1,yaw^2,yaw^3,yaw^4,yaw^5,yaw^6,yaw^7"
)


def _fixed_axes_scenario() -> Scenario:
    """Zero shear angles, no rotation, with a translation and a centre: straight-line motion."""
    return load_scenario(
        {
            "name": "fixed-axes",
            "initial_positions": [
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 1.2],
                [0.0, 1.2, 1.5],
                [1.0, 1.0, 1.0],
            ],
            "final": {"principal_strains": [1.5, 0.8, 1.2]},
            "duration": 20.0,
            "translation": [0.5, -0.2, 0.3],
            "center": [0.5, 0.5, 1.0],
        }
    )


def _parse(path) -> np.ndarray:
    """The CSV as an array (pieces, 33), header checked independently of the exporter."""
    lines = path.read_text().splitlines()
    assert lines[0] == EXPECTED_HEADER
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert rows.ndim == 2 and rows.shape[1] == 33
    return rows


def _evaluate(rows: np.ndarray, t: np.ndarray, order: int = 0) -> np.ndarray:
    """x, y, z (K, 3) of the order-th derivative at t from the start (independent evaluator)."""
    knots = np.concatenate([[0.0], np.cumsum(rows[:, 0])])
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(rows) - 1)
    s = t - knots[k]
    out = np.zeros((len(t), 3))
    for axis in range(3):
        coeffs = rows[k, 1 + 8 * axis : 9 + 8 * axis]
        for p in range(order, 8):
            fact = np.prod(np.arange(p - order + 1, p + 1)) if order else 1.0
            out[:, axis] += coeffs[:, p] * fact * s ** (p - order)
    return out


def test_header_constant() -> None:
    assert HEADER == EXPECTED_HEADER


def test_fixed_axes_is_exactly_one_quintic_per_drone(tmp_path) -> None:
    """One quintic, written as two rows of T/2 (Crazyswarm's loader needs two rows)."""
    scen = _fixed_axes_scenario()
    plan = scen.plan()
    T = plan.duration
    res = export_scenario(scen, tmp_path / "out", "crazyswarm")
    assert res.exact and set(res.pieces.values()) == {2}
    E_f = np.diag(plan.final_strains)
    for i, name in enumerate(scen.agents):
        rows = _parse(tmp_path / "out" / f"{name}.csv")
        assert rows.shape == (2, 33) and rows[:, 0].tolist() == [T / 2, T / 2]
        # the second row is the first's quintic shifted by T/2 (Taylor), so still a quintic
        np.testing.assert_array_equal(rows[1, 1:].reshape(4, 8)[:, 6:], 0.0)
        r0 = plan.initial_positions[i]
        delta = (E_f - np.eye(3)) @ (r0 - plan.center) + plan.translation  # D = r_i(T) - r_i0
        c = rows[0, 1:].reshape(4, 8)
        np.testing.assert_array_equal(c[:, [1, 2, 6, 7]], 0.0)
        np.testing.assert_array_equal(c[3], 0.0)  # yaw
        np.testing.assert_array_equal(c[:3, 0], r0)
        np.testing.assert_allclose(c[:3, 3], 10 * delta / T**3, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c[:3, 4], -15 * delta / T**4, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c[:3, 5], 6 * delta / T**5, rtol=1e-12, atol=1e-15)
        t = np.linspace(0.0, T, 501)
        np.testing.assert_allclose(_evaluate(rows, t), plan.positions(t)[:, i], atol=1e-12)
        # the quintic's derivatives are the plan's velocity and acceleration, exactly
        np.testing.assert_allclose(_evaluate(rows, t, 1), plan.velocities(t)[:, i], atol=1e-13)
        np.testing.assert_allclose(_evaluate(rows, t, 2), plan.accelerations(t)[:, i], atol=1e-13)


@pytest.mark.parametrize("name", ["paper-2d", "paper-3d"])
def test_fitted_trajectories_track_the_plan(tmp_path, name: str) -> None:
    scen = load_scenario(name)
    plan = scen.plan()
    res = export_scenario(scen, tmp_path / "out", "crazyswarm2")
    assert not res.exact
    t = np.linspace(0.0, plan.duration, 3001)
    ref = plan.positions(plan.t0 + t)
    for i, agent in enumerate(scen.agents):
        rows = _parse(tmp_path / "out" / f"{agent}.csv")
        assert 2 <= len(rows) <= 31 and len(rows) == res.pieces[agent]
        assert rows[:, 0].sum() == pytest.approx(plan.duration, rel=1e-12)
        np.testing.assert_array_equal(rows[:, 25:], 0.0)  # yaw 0
        err = np.linalg.norm(_evaluate(rows, t) - ref[:, i], axis=1).max()
        assert err < 1e-3
        assert err <= res.max_errors[agent] * 1.05 + 1e-9  # the reported error is honest
        # C2 at the knots and at rest at both ends
        knots = np.cumsum(rows[:, 0])[:-1]
        for order in range(3):
            left = _evaluate(rows, knots - 1e-9, order)
            right = _evaluate(rows, knots, order)
            np.testing.assert_allclose(left, right, atol=1e-6)
        ends = np.array([0.0, plan.duration])
        np.testing.assert_allclose(_evaluate(rows, ends, 1), 0.0, atol=1e-12)
        np.testing.assert_allclose(_evaluate(rows, ends, 2), 0.0, atol=1e-12)
        traj = read_trajectory_csv(tmp_path / "out" / f"{agent}.csv")
        np.testing.assert_allclose(traj.evaluate(t), ref[:, i], atol=1e-3)


# Derivative error constants of the fit (see the test below): measured 10.6-11.5 and 122-136
# over paper-2d/paper-3d and max_error 1e-2 ... 1e-6; the bounds keep a ~1.5x margin.
VEL_ERROR_RATIO, ACC_ERROR_RATIO = 16.0, 200.0


@pytest.mark.parametrize("name", ["paper-2d", "paper-3d"])
def test_exported_velocity_and_acceleration_follow_the_plan(tmp_path, name: str) -> None:
    """The CSV polynomials' first and second derivatives against the plan's r-dot and r-ddot.

    At the knots they are the plan's exact values (quintic Hermite data). Inside a piece of
    length h the error e = p - r is bounded by the reported max error eps and has the fit's
    residual shape, which depends on the piece's tau-interval only (not on T), so
    |e'| <= c1 eps / h and |e''| <= c2 eps / h^2 with constants c1, c2 of the scheme.
    """
    scen = load_scenario(name)
    plan = scen.plan()
    res = export_scenario(scen, tmp_path / "out", "crazyswarm")
    # the fitted pieces (a single one is written as two halves of the same polynomial)
    fitted = {f.agent: f.n_pieces for f in fit_plan(plan, agents=scen.agents)}
    t = np.linspace(0.0, plan.duration, 6001)
    ref = plan.sample(plan.t0 + t)
    for i, agent in enumerate(scen.agents):
        path = tmp_path / "out" / f"{agent}.csv"
        rows = _parse(path)
        traj = read_trajectory_csv(path)
        assert len(rows) == max(2, fitted[agent])
        h = plan.duration / fitted[agent]
        eps = res.max_errors[agent]
        for order, want, bound in (
            (1, ref.velocities[:, i], VEL_ERROR_RATIO * eps / h),
            (2, ref.accelerations[:, i], ACC_ERROR_RATIO * eps / h**2),
        ):
            for got in (_evaluate(rows, t, order), traj.evaluate(t, order)):
                err = np.linalg.norm(got - want, axis=1).max()
                assert err <= bound, (agent, order, err, bound)
        knots = np.linspace(0.0, plan.duration, fitted[agent] + 1)
        at_knots = plan.sample(plan.t0 + knots)
        np.testing.assert_allclose(_evaluate(rows, knots, 1), at_knots.velocities[:, i], atol=1e-8)
        np.testing.assert_allclose(
            _evaluate(rows, knots, 2), at_knots.accelerations[:, i], atol=1e-8
        )


def test_export_with_t0_starts_at_t0_and_holds_before(tmp_path) -> None:
    """t0 > 0: the file's t = 0 is the scenario's t0; before it the start shape holds."""
    t0 = 4.0
    scen = load_scenario("paper-3d", t0=t0)
    plan = scen.plan()
    res = export_scenario(scen, tmp_path / "out", "crazyswarm", initial_z=None)
    base = export_scenario(load_scenario("paper-3d"), tmp_path / "base", "crazyswarm")
    assert res.t0 == t0 and res.duration == plan.duration == 30.0
    manifest = json.loads((tmp_path / "out" / "export.json").read_text())
    assert manifest["t0_s"] == t0 and manifest["duration_s"] == 30.0
    assert (
        f"(t0 = {t0:g} s of the scenario is the file's t = 0)"
        in (tmp_path / "out" / "README.md").read_text()
    )
    assert res.pieces == base.pieces
    cfs = yaml.safe_load((tmp_path / "out" / "crazyflies.yaml").read_text())["crazyflies"]
    np.testing.assert_allclose([c["initialPosition"] for c in cfs], scen.positions_array)

    s = np.linspace(0.0, plan.duration, 3001)
    ref = plan.sample(t0 + s)
    before = plan.sample(np.linspace(0.0, t0, 9))  # the held start: E = I, at rest
    np.testing.assert_allclose(before.positions, np.broadcast_to(plan.initial_positions, (9, 8, 3)))
    np.testing.assert_array_equal(before.velocities, 0.0)
    for i, agent in enumerate(scen.agents):
        rows = _parse(tmp_path / "out" / f"{agent}.csv")
        assert rows[:, 0].sum() == pytest.approx(plan.duration, rel=1e-12)  # T, not t0 + T
        # the same manoeuvre as with t0 = 0, shifted in time
        base_rows = _parse(tmp_path / "base" / f"{agent}.csv")
        np.testing.assert_allclose(rows[:, 0], base_rows[:, 0], rtol=1e-12)
        for order in range(3):
            np.testing.assert_allclose(
                _evaluate(rows, s, order), _evaluate(base_rows, s, order), atol=1e-9
            )
        start = _evaluate(rows, np.array([0.0]))[0]
        np.testing.assert_allclose(before.positions[:, i], np.tile(start, (9, 1)), atol=1e-12)
        np.testing.assert_allclose(_evaluate(rows, np.array([0.0]), 1), 0.0, atol=1e-12)
        end = _evaluate(rows, np.array([plan.duration]))[0]
        np.testing.assert_allclose(end, plan.positions(plan.end_time)[i], atol=1e-9)
        err = np.linalg.norm(_evaluate(rows, s) - ref.positions[:, i], axis=1).max()
        assert err <= res.max_errors[agent] * 1.05 + 1e-9 and err < 1e-3
        verr = np.linalg.norm(_evaluate(rows, s, 1) - ref.velocities[:, i], axis=1).max()
        assert verr <= VEL_ERROR_RATIO * res.max_errors[agent] * len(rows) / plan.duration

    # the exact case too: one quintic over [t0, t0 + T]
    fixed = load_scenario(_fixed_axes_scenario(), t0=2.5)
    plan = fixed.plan()
    res = export_scenario(fixed, tmp_path / "fixed", "crazyswarm")
    assert res.exact and res.t0 == 2.5
    s = np.linspace(0.0, plan.duration, 501)
    for i, agent in enumerate(fixed.agents):
        rows = _parse(tmp_path / "fixed" / f"{agent}.csv")
        assert rows.shape == (2, 33)  # the closed-form quintic (in two halves), no fit
        np.testing.assert_array_equal(rows[0, 1:].reshape(4, 8)[:, [1, 2, 6, 7]], 0.0)
        np.testing.assert_array_equal(rows[1, 1:].reshape(4, 8)[:, [6, 7]], 0.0)
        for order, want in enumerate((plan.positions, plan.velocities, plan.accelerations)):
            np.testing.assert_allclose(_evaluate(rows, s, order), want(2.5 + s)[:, i], atol=1e-12)


def test_tighter_accuracy_needs_more_pieces() -> None:
    plan = load_scenario("paper-3d").plan()
    loose = fit_plan(plan, max_error=1e-2)
    tight = fit_plan(plan, max_error=1e-6)
    assert all(a.n_pieces <= b.n_pieces for a, b in zip(loose, tight, strict=True))
    assert max(t.max_error for t in tight) < 1e-6


def test_crazyswarm_yaml(tmp_path) -> None:
    scen = load_scenario("paper-3d")
    export_scenario(scen, tmp_path / "out", "crazyswarm", channel=90, cf_type="cf21")
    data = yaml.safe_load((tmp_path / "out" / "crazyflies.yaml").read_text())
    cfs = data["crazyflies"]
    assert [c["id"] for c in cfs] == list(range(1, 9))
    assert {c["channel"] for c in cfs} == {90} and {c["type"] for c in cfs} == {"cf21"}
    pos = np.array([c["initialPosition"] for c in cfs])
    np.testing.assert_allclose(pos[:, :2], scen.positions_array[:, :2])
    np.testing.assert_array_equal(pos[:, 2], 0.0)  # on the floor below the start


def test_crazyswarm2_yaml(tmp_path) -> None:
    scen = load_scenario("paper-2d")
    export_scenario(scen, tmp_path / "out", "crazyswarm2", initial_z=None)
    data = yaml.safe_load((tmp_path / "out" / "crazyflies.yaml").read_text())
    assert data["fileversion"] == 3
    robots = data["robots"]
    assert list(robots) == scen.agents
    assert robots["cf6"]["uri"] == "radio://0/80/2M/E7E7E7E706"
    assert robots["cf1"]["enabled"] is True and robots["cf1"]["type"] == "default"
    np.testing.assert_allclose(
        [r["initial_position"] for r in robots.values()], scen.positions_array
    )
    mocap = data["robot_types"]["default"]["motion_capture"]
    assert mocap["tracking"] == "librigidbodytracker" and "enabled" not in mocap  # fileversion 3
    assert data["all"]["firmware_logging"]["enabled"] is True
    assert data["all"]["firmware_params"]["stabilizer"] == {"estimator": 2, "controller": 2}
    head = (tmp_path / "out" / "crazyflies.yaml").read_text()
    assert "mocap:=False" in head  # the LPS advice fileversion 3 follows


def test_readme_and_manifest(tmp_path) -> None:
    res = export_scenario(load_scenario("paper-2d"), tmp_path / "out", "crazyswarm")
    text = (tmp_path / "out" / "README.md").read_text()
    assert "relative=False" in text and "no hold phase" in text and "10 cm" in text
    for agent, n in res.pieces.items():
        assert f"| {agent} |" in text and f"| {n} |" in text
    manifest = json.loads((tmp_path / "out" / "export.json").read_text())
    assert manifest["pieces"] == res.pieces
    assert sorted(p.name for p in res.files) == sorted(p.name for p in (tmp_path / "out").iterdir())


def test_impossible_accuracy_fails_cleanly(tmp_path) -> None:
    # 1e-12 m is reachable (about 20 pieces); below float resolution of metres it is not
    with pytest.raises(ExportError, match=r"cf\d+: the best fit with 31 pieces deviates .* mm"):
        export_scenario(load_scenario("paper-3d"), tmp_path / "out", max_error=1e-15)
    assert not list(tmp_path.iterdir())  # no out dir, no temp dir
    with pytest.raises(ExportError, match="max_error = 0.001 mm"):
        export_scenario(load_scenario("paper-3d"), tmp_path / "out", max_error=1e-6, max_pieces=2)
    assert not list(tmp_path.iterdir())


def test_refuses_foreign_folder_and_replaces_previous_export(tmp_path) -> None:
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(ExportError, match="not empty"):
        export_scenario(load_scenario("paper-2d"), foreign)
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]

    out = tmp_path / "out"
    export_scenario(load_scenario("paper-3d"), out)
    assert (out / "cf8.csv").exists()
    export_scenario(load_scenario("paper-2d"), out, "crazyswarm2")  # 6 drones: cf7, cf8 go
    assert sorted(p.name for p in out.glob("cf*.csv")) == [f"cf{i}.csv" for i in range(1, 7)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "out"]


def test_bad_options(tmp_path) -> None:
    scen = load_scenario("paper-2d")
    with pytest.raises(ExportError, match="flavor"):
        export_scenario(scen, tmp_path / "o", "crazyswarm3")  # type: ignore[arg-type]
    with pytest.raises(ExportError, match="max_pieces"):
        export_scenario(scen, tmp_path / "o", max_pieces=32)
    with pytest.raises(ExportError, match="channel"):
        export_scenario(scen, tmp_path / "o", channel=200)
    assert not list(tmp_path.iterdir())
