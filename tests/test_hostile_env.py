"""Hostile env input: bounded render size and work per step, episodes bounded up front,
finite observations at the shortest allowed duration."""

from __future__ import annotations

import numpy as np
import pytest

import agents
import cdeform_env
from cdeform_env.common.errors import OptionError, ScenarioError, ValidationError
from cdeform_env.flight.rollout import MAX_RECORDED_AGENT_STEPS, check_episode_size, fly
from cdeform_env.planner.scenario import load_scenario


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"render_size": (100000, 100000)}, "render_size"),
        ({"render_size": (640, 0)}, "render_size"),
        ({"render_size": (float("inf"), 480)}, "render_size"),
        ({"render_size": (True, 480)}, "render_size"),
        ({"neighbors": 10**9}, "neighbors"),
        ({"physics_hz": 10**12}, "physics_hz"),
        ({"control_hz": 10**12}, "control_hz"),
        ({"reward_weights": {"crash": 1e308, "separation": 1e308}}, "reward_weights.separation"),
        ({"reward_weights": {"tracking_scale": 1e-320}}, "reward_weights.tracking_scale"),
        ({"wind": {"mean": [1e308, 0, 0]}}, "wind.mean"),
        ({"wind": {"mean": [1, 0, 0], "gust_tau": float("inf")}}, "wind.gust_tau"),
        ({"wind": {"mean": [1, 0, 0], "cd_area": 1e300}}, "wind.cd_area"),
    ],
)
def test_sizes_that_would_abort_or_never_end_are_option_errors(options, field):
    with pytest.raises(OptionError) as info:
        cdeform_env.EnvOptions(**options)
    assert info.value.field == field


def test_the_largest_render_size_is_accepted():
    assert cdeform_env.EnvOptions(render_size=(4096, 16)).render_size == (4096, 16)


def test_tiny_durations_are_refused_and_the_smallest_gives_finite_observations():
    with pytest.raises(ScenarioError, match="duration"):
        cdeform_env.make_env(load_scenario("paper-2d", duration=1e-300))
    env = cdeform_env.make_env(load_scenario("paper-2d", duration=1e-3, hold=0.04), profile="ideal")
    try:
        obs, _ = env.reset(seed=0)
        assert all(np.isfinite(o).all() for o in obs.values())
        obs, *_ = env.step(
            {
                a: np.asarray(env.scenario.positions_array[i].tolist() + [0] * 7)
                for i, a in enumerate(env.agents)
            }
        )
        assert all(np.isfinite(o).all() for o in obs.values())
    finally:
        env.close()


def test_episodes_beyond_the_limits_are_refused_before_the_first_step():
    with pytest.raises(ValidationError, match="recorded agent-steps") as info:
        check_episode_size(1e5, 50, 8)
    assert info.value.field == "episode"
    assert check_episode_size(MAX_RECORDED_AGENT_STEPS / 50 / 8, 50, 8) * 8 <= (
        MAX_RECORDED_AGENT_STEPS
    )
    env = cdeform_env.make_env(load_scenario("paper-2d", duration=0.5, hold=0.1), profile="ideal")
    try:
        ctrl = agents.make("pid", env)
        with pytest.raises(ValidationError, match="max_steps: got 3") as info:
            fly(env, ctrl, max_steps=3)
        assert env.t == 0.0  # nothing was flown
        assert len(fly(env, ctrl, max_steps=30).t) == 31
    finally:
        env.close()
