"""What clients of the env rely on: ended_agents modes, numeric infos, state(), max_cycles, render.

One drone's motors are cut (rpm level on the idealised world) so it crashes after ~0.45 s;
each mode must then report it as documented in EnvOptions.ended_agents.
"""

from __future__ import annotations

import numpy as np
import pytest

import cdeform_env
from cdeform_env import load_scenario
from cdeform_env.common.errors import OptionError
from cdeform_env.flight.env.events import EVENT_CODES, NO_EVENT
from cdeform_env.flight.env.global_state import STATE_FIELDS

TRIO = load_scenario(
    {
        "name": "trio",
        "initial_positions": [[1.0, 1.0, 1.0], [2.0, 1.0, 1.0], [1.0, 2.0, 1.0]],
        "final": {"principal_strains": [1.0, 1.0, 1.0]},
        "duration": 1.0,
        "hold": 0.2,
    }
)
RPM = {"action_type": "rpm", "profile": "ideal"}
OFF = np.full(4, -1.0)


def _fly(env, until_done: bool = True):
    """Cut cf2's motors; step to the end. Returns the per-step (agents, obs, rew, term, trunc,
    infos) list."""
    env.reset(seed=0)
    steps = []
    while env.agents:
        agents = list(env.agents)
        out = env.step({a: OFF if a == "cf2" else env.hover_action for a in agents})
        steps.append((agents, *out))
    return steps


def test_freeze_keeps_the_ended_agent_with_zero_observations() -> None:
    env = cdeform_env.make_env(TRIO, **RPM)
    assert env.options.ended_agents == "freeze"  # the default
    steps = _fly(env)
    crash_at = next(k for k, s in enumerate(steps) if s[5]["cf2"]["event"] != NO_EVENT)
    assert 15 < crash_at < 30  # free fall from 1 m: ~0.45 s at 50 Hz
    for agents, obs, rew, term, trunc, infos in steps[:-1]:
        assert agents == ["cf1", "cf2", "cf3"]  # every agent listed, every step
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(agents)
        assert not any(term.values()) and not any(trunc.values())
    agents, obs, rew, term, trunc, infos = steps[crash_at]
    assert rew["cf2"] < -1.0 and obs["cf2"].any()  # its last real observation, crash penalty
    for _, obs, rew, _, _, infos in steps[crash_at + 1 :]:
        assert not obs["cf2"].any() and obs["cf2"].dtype == np.float32
        assert rew["cf2"] == 0.0 and infos["cf2"]["event"] == EVENT_CODES["crash"]
        assert obs["cf1"].any() and rew["cf1"] > 0.5  # the others fly on
    _, _, _, term, trunc, _ = steps[-1]
    assert term == {"cf1": False, "cf2": True, "cf3": False}
    assert trunc == {"cf1": True, "cf2": False, "cf3": True}
    assert len(steps) == env.max_cycles == 60
    env.close()


def test_end_team_and_remove() -> None:
    env = cdeform_env.make_env(TRIO, ended_agents="end_team", **RPM)
    steps = _fly(env)
    _, _, _, term, trunc, infos = steps[-1]
    assert 15 < len(steps) < 30  # the crash ended the team's episode
    assert term == {"cf1": False, "cf2": True, "cf3": False}
    assert trunc == {"cf1": True, "cf2": False, "cf3": True}
    assert env.agents == []
    env.close()
    env = cdeform_env.make_env(TRIO, ended_agents="remove", **RPM)
    steps = _fly(env)
    assert len(steps) == 60 and steps[-1][0] == ["cf1", "cf3"]
    env.close()


def test_infos_hold_only_numbers_and_arrays() -> None:
    env = cdeform_env.make_env(TRIO, **RPM)
    for _, _, _, _, _, infos in _fly(env)[::5]:
        for info in infos.values():
            for key, value in info.items():
                assert isinstance(value, (int, float, np.ndarray)), (key, value)
                assert np.asarray(value).dtype.kind in "if"
    env.close()


def test_state_is_the_true_global_state() -> None:
    env = cdeform_env.make_env(TRIO, **RPM)
    env.reset(seed=0)
    block = sum(size for _, size in STATE_FIELDS)
    assert env.state_space.shape == (3 * block + 1,)
    state = env.state()
    assert state.dtype == np.float32 and env.state_space.contains(state)
    per = state[:-1].reshape(3, block)
    np.testing.assert_allclose(per[:, 0:3], TRIO.positions_array, atol=1e-6)  # pos
    np.testing.assert_allclose(per[:, 12:15], TRIO.positions_array, atol=1e-6)  # ref_pos
    assert per[:, -1].tolist() == [1.0, 1.0, 1.0] and state[-1] == 0.0  # alive, tau
    for _ in range(30):
        env.step({a: OFF if a == "cf2" else env.hover_action for a in env.agents})
    per = env.state()[:-1].reshape(3, block)
    assert per[:, -1].tolist() == [1.0, 0.0, 1.0]  # cf2 crashed
    assert per[1, 2] < 0.1  # its frozen true z: where it hit the ground
    env.close()


def test_max_cycles_option_and_attribute() -> None:
    env = cdeform_env.make_env(TRIO, max_cycles=7, **RPM)
    env.reset(seed=0)
    n = 0
    while env.agents:
        env.step({a: env.hover_action for a in env.agents})
        n += 1
    assert n == 7
    env.max_cycles = 80  # longer than the scenario's 60 steps: the final shape holds
    env.reset(seed=0)
    while env.agents:
        _, _, _, trunc, _ = env.step({a: env.hover_action for a in env.agents})
        n += 1
    assert n == 87 and all(trunc.values())
    with pytest.raises(OptionError, match="max_cycles"):
        env.max_cycles = 0
    env.close()
    with pytest.raises(OptionError, match="ended_agents"):
        cdeform_env.make_env(TRIO, ended_agents="vanish")


def test_render_takes_an_optional_mode() -> None:
    env = cdeform_env.make_env(TRIO, render_mode="rgb_array", render_size=(64, 48), **RPM)
    env.reset(seed=0)
    for mode in (None, "rgb_array"):  # RLlib calls render(render_mode) with its own attribute
        img = env.render(mode)
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    with pytest.raises(OptionError, match="human"):
        env.render("human")
    env.close()


@pytest.mark.parametrize("mode", ["freeze", "remove", "end_team"])
def test_pettingzoo_api_tests_with_crashing_drones(mode: str) -> None:
    """PettingZoo's own parallel, AEC and seed tests, random actions near the floor (crashes)."""
    import warnings

    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

    from tests.clients import LOW

    options = {"action_type": "velocity", "ended_agents": mode}
    env = cdeform_env.make_env(LOW, **options)
    env.action_space("cf1").seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no "live agent was not given ..." warnings
        parallel_api_test(env, num_cycles=100)
    assert env.snapshot()["events"], "random actions 0.3 m above the floor crash some drone"
    env.close()
    aec = cdeform_env.env(LOW, **options)
    api_test(aec, num_cycles=100)
    aec.close()
    parallel_seed_test(lambda: cdeform_env.parallel_env(LOW, **options), num_cycles=30)
