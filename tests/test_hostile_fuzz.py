"""Fuzz (hypothesis): scenario dicts and action dicts give a clear error or a finite result.

"Clear error": the project's own error (a CdeformError for scenarios, the documented
ValueError for actions) on one line. "Finite result": a scenario whose plan samples are finite
at the start, the middle and the end of its episode; a step whose observations and rewards are
finite. Nothing else (no TypeError, OverflowError, RecursionError, NaN) may come out.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cdeform_env
from cdeform_env.common.errors import CdeformError
from cdeform_env.planner.scenario import load_scenario

FIELDS = [
    "name", "initial_positions", "final", "duration", "hold", "delta", "radius", "t0",
    "rotation", "translation", "center", "leaders", "arena", "relative", "unknown",
]  # fmt: skip

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10, max_value=10),
    st.sampled_from([0.0, 1e-300, 1e-3, 1e6, 1e7, 1e308, -1.0]),
    st.integers(min_value=-(2**70), max_value=2**70),
)
SCALARS = st.one_of(NUMBERS, st.none(), st.booleans(), st.text(max_size=8))
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=12,
)
VEC3 = st.lists(NUMBERS, min_size=3, max_size=3)
POSITIONS = st.lists(VEC3, min_size=1, max_size=6)
FINAL = st.one_of(
    st.fixed_dictionaries({"principal_strains": VEC3}, optional={"angles": VEC3}),
    st.fixed_dictionaries({"E": st.lists(VEC3, min_size=3, max_size=3)}),
    VALUES,
)
TYPED = {
    "initial_positions": POSITIONS,
    "final": FINAL,
    "rotation": VEC3,
    "translation": VEC3,
    "center": st.one_of(VEC3, st.just("centroid")),
    "arena": st.fixed_dictionaries({"low": VEC3, "high": VEC3}),
    "leaders": st.lists(st.sampled_from(["cf1", "cf2", "cf3", "cf4", "cf9"]), max_size=4),
}


@st.composite
def scenario_dicts(draw: st.DrawFn) -> dict:
    """Mostly well-typed scenarios with hostile numbers, some with hostile shapes."""
    data = {
        "initial_positions": [[1.0, 1.0, 1.0], [2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]],
        "final": {"principal_strains": [1.1, 0.9, 0.8]},
        "duration": 5.0,
    }
    for key in draw(st.lists(st.sampled_from(FIELDS), max_size=4, unique=True)):
        typed = TYPED.get(key)
        data[key] = draw(typed | VALUES if typed is not None else NUMBERS | VALUES)
    return data


def _finite_plan(scen) -> None:
    times = [0.0, scen.t0 + 0.5 * scen.duration, scen.episode_time]
    sample = scen.plan().sample(np.array(times))
    for name in ("positions", "velocities", "accelerations"):
        arr = getattr(sample, name)
        assert np.isfinite(arr).all() and np.isfinite(arr.astype(np.float32)).all(), name


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_dicts())
def test_scenario_dicts_give_a_clear_error_or_a_finite_plan(data):
    try:
        scen = load_scenario(data, allow_unsafe=True)
    except CdeformError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 600, text
        return
    _finite_plan(scen)
    assert math.isfinite(scen.episode_time)


_ENV: dict = {}


def _env():
    if "env" not in _ENV:
        scen = load_scenario("paper-2d", duration=0.5, hold=10.0)
        _ENV["env"] = cdeform_env.make_env(scen, profile="ideal", action_type="velocity")
        _ENV["env"].reset(seed=0)
    return _ENV["env"]


ACTION = st.one_of(
    st.lists(NUMBERS, min_size=3, max_size=3),
    st.lists(NUMBERS, max_size=5),
    SCALARS,
    VALUES,
)


@st.composite
def action_dicts(draw: st.DrawFn) -> dict:
    names = ["cf1", "cf2", "cf3", "cf4", "cf5", "cf6"]
    chosen = draw(st.lists(st.sampled_from([*names, "cf7", "x"]), max_size=7, unique=True))
    keys = names if draw(st.booleans()) else chosen
    return {k: draw(ACTION) for k in keys}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(action_dicts())
def test_action_dicts_give_a_clear_error_or_a_finite_step(actions):
    env = _env()
    if not env.agents:
        env.reset(seed=0)
    try:
        obs, rewards, _, _, infos = env.step(actions)
    except ValueError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 600, text
        return
    for agent, o in obs.items():
        assert np.isfinite(o).all(), agent
        assert math.isfinite(rewards[agent]), agent


def teardown_module() -> None:
    env = _ENV.pop("env", None)
    if env is not None:
        env.close()
