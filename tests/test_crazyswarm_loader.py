"""`cdeform export` output read back the way Crazyswarm and Crazyswarm2 read it.

Crazyswarm's ``ros_ws/src/crazyswarm/scripts/uav_trajectory.py`` (USC-ACTLab/crazyswarm, read at
commit bde4984) is not vendored: CI has no network, so ``crazyswarm_loadcsv`` below reproduces
its behaviour: ``np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(33))`` WITHOUT
``ndmin``, then one piece per row of the result (``row[0]`` the duration, ``row[1:9]`` ...
``row[25:33]`` x, y, z, yaw) and the total duration ``np.sum(data[:, 0])``; evaluation finds the
first piece with ``t < start + duration`` and runs Horner's rule. A one-row file becomes a 1-D
array there, and both the row loop and ``data[:, 0]`` fail with IndexError.

The Crazyswarm2 checks read the keys its ``launch.py`` and C++ ``crazyflie_server.cpp``
(IMRCLab/crazyswarm2, commit f6154e2) look up without a default.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cdeform_env.outputs.export.crazyswarm import export_scenario
from cdeform_env.planner.scenario import load_scenario

SCENARIOS = ["paper-2d", "paper-3d", "grid-1", "grid-4", "grid-9", "narrow-passage", "slanted-slot"]


def crazyswarm_loadcsv(path) -> tuple[list[tuple[float, np.ndarray]], float]:
    """Pieces (duration, (4, 8) coefficients) and total duration, as Crazyswarm loads them."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(33))
    pieces = [(row[0], np.stack([row[1:9], row[9:17], row[17:25], row[25:33]])) for row in data]
    return pieces, float(np.sum(data[:, 0]))


def crazyswarm_eval(pieces, t: float) -> np.ndarray | None:
    """x, y, z at t: the first piece with t < its end, Horner's rule (None past the end)."""
    start = 0.0
    for duration, c in pieces:
        if t < start + duration:
            s, out = t - start, np.zeros(3)
            for k in range(7, -1, -1):
                out = out * s + c[:3, k]
            return out
        start += duration
    return None


def test_the_loader_rejects_a_one_row_file_as_crazyswarm_does(tmp_path) -> None:
    header = ",".join(["Duration"] + [f"c{k}" for k in range(32)])
    one = tmp_path / "one.csv"
    one.write_text(header + "\n" + ",".join(["2.0"] + ["0.5"] * 32) + "\n")
    with pytest.raises(IndexError):
        crazyswarm_loadcsv(one)
    two = tmp_path / "two.csv"
    two.write_text(header + "\n" + ("\n".join([",".join(["1.0"] + ["0.5"] * 32)] * 2)) + "\n")
    pieces, duration = crazyswarm_loadcsv(two)
    assert len(pieces) == 2 and duration == 2.0


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("flavor", ["crazyswarm", "crazyswarm2"])
def test_every_export_loads_in_crazyswarm(tmp_path, name: str, flavor: str) -> None:
    scen = load_scenario(name)
    plan = scen.plan()
    res = export_scenario(scen, tmp_path / "out", flavor)
    t = np.linspace(0.0, plan.duration, 97, endpoint=False)
    want = plan.positions(plan.t0 + t)
    for i, agent in enumerate(scen.agents):
        pieces, duration = crazyswarm_loadcsv(tmp_path / "out" / f"{agent}.csv")
        assert len(pieces) == res.pieces[agent] >= 2
        assert duration == pytest.approx(plan.duration, rel=1e-12)
        got = np.array([crazyswarm_eval(pieces, float(x)) for x in t])
        err = np.linalg.norm(got - want[:, i], axis=1).max()
        assert err <= res.max_errors[agent] * 1.05 + 1e-9 and err < 1e-3  # sampled: 5 %


def test_a_one_piece_trajectory_scenario_exports_two_rows(tmp_path) -> None:
    """A user's one-piece CSV, flown as a trajectory scenario and exported: two rows."""
    header = ",".join(
        ["Duration"]
        + [f"{a}^{k}" for a in "xyz" for k in range(8)]
        + [f"yaw^{k}" for k in range(8)]
    )
    T, D = 4.0, np.array([0.3, -0.2, 0.1])
    rows = []
    for i, start in enumerate(([1.0, 1.0, 1.0], [2.0, 1.0, 1.0])):
        c = np.zeros((4, 8))
        c[:3, 0] = start
        c[:3, 3], c[:3, 4], c[:3, 5] = 10 * D / T**3, -15 * D / T**4, 6 * D / T**5
        path = tmp_path / f"one{i}.csv"
        path.write_text(
            header + "\n" + ",".join(repr(float(v)) for v in [T, *c.reshape(-1)]) + "\n"
        )
        rows.append(path)
    scen = load_scenario(
        {"name": "one-piece", "trajectories": {"cf1": str(rows[0]), "cf2": str(rows[1])}}
    )
    res = export_scenario(scen, tmp_path / "out", "crazyswarm")
    assert res.pieces == {"cf1": 2, "cf2": 2}
    for agent, start in (("cf1", [1.0, 1.0, 1.0]), ("cf2", [2.0, 1.0, 1.0])):
        pieces, duration = crazyswarm_loadcsv(tmp_path / "out" / f"{agent}.csv")
        assert duration == T and [p[0] for p in pieces] == [T / 2, T / 2]
        for x in (0.0, 1.0, 2.0, 3.5):
            b = 6 * (x / T) ** 5 - 15 * (x / T) ** 4 + 10 * (x / T) ** 3
            np.testing.assert_allclose(crazyswarm_eval(pieces, x), start + b * D, atol=1e-12)


def test_crazyswarm2_yaml_has_every_key_its_servers_read(tmp_path) -> None:
    export_scenario(load_scenario("paper-3d"), tmp_path / "out", "crazyswarm2")
    cfg = yaml.safe_load((tmp_path / "out" / "crazyflies.yaml").read_text())
    assert cfg["fileversion"] == 3
    for name, robot in cfg["robots"].items():
        # launch.py: robots.<name>.enabled/type, the type's motion_capture.tracking and, for
        # librigidbodytracker, marker, dynamics and the robot's initial_position
        kind = cfg["robot_types"][robot["type"]]
        assert robot["enabled"] is True and len(robot["initial_position"]) == 3
        if kind["motion_capture"]["tracking"] == "librigidbodytracker":
            assert kind["motion_capture"]["marker"] and kind["motion_capture"]["dynamics"]
        # the C++ server: robots.<name>.uri, then all.firmware_logging.enabled (no default)
        assert robot["uri"].startswith("radio://0/80/2M/E7E7E7E7") and name.startswith("cf")
    logging = cfg["all"]["firmware_logging"]
    assert isinstance(logging["enabled"], bool)
    for topic in logging.get("default_topics", {}).values():
        assert isinstance(topic["frequency"], int)  # read with get<int>() when the topic is on
    params = cfg["all"]["firmware_params"]  # set on every drone
    assert params["commander"]["enHighLevel"] == 1  # the high-level commander flies the CSVs
    assert params["stabilizer"]["estimator"] == 2  # Kalman: needed for Loco Positioning
